# One actuator's value: name as in the vehicle file, value in unit.
string name
float64 value
string unit   # rpm (propeller), N (tunnel thruster) or rad (control surface)
