"""What a study is: scenario files (network, demand, ego, obstacles, operator, fleet)."""
