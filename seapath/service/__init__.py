"""The service: the daemon loop, the processor and its collaborators, replay and recording."""
