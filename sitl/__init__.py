"""sitl: the plant process. Truth dynamics, rotors, sensors, and the simulators around them."""
