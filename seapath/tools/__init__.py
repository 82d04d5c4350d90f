"""User tools beside the daemon: the terminal console and the solution report."""
