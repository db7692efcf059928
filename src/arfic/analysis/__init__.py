"""Analysis on top of the simulator: closed-loop linearisation and checks, identification, tuning."""
