"""Consumers of the estimated wrench: Kalman-fused impedance control, SB3 agents, closed-loop evaluation."""
