"""One-question studies: each answers one question about the method or the simulator (an oracle k_F,z
schedule, moment sources, a scripted G7 insertion, the force floor, gain profiles, variation ablation)."""
