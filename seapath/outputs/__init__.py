"""What leaves the service: output ports, telegram composition, the solution files, zenoh."""
