"""Remote operators: the simulated operator of Algorithm 1 and the control centre shared by
a fleet."""
