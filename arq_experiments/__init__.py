"""The experiments harness: the only package that uses both the companion and the simulator.

It flies the real companion against the simulated world (lockstep runner, collision, step and circle
experiments, the slider validation, the demo) and owns the `arq-sim` entry point. The simulator
proper (sim_bridge) does not know the companion exists (docs/architecture.md).
"""
