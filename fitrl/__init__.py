"""fitrl: robust, compliant precision peg-in-hole assembly as a TorchRL pipeline.

Implements FVFC-MTRL-PD (Wang et al., "A robust and compliant robotic assembly control strategy for
batch precision assembly task with uncertain fit types and fit amounts") over a batched MuJoCo
simulator. See ``README.md`` and ``../shared/METHOD.md`` for the equations.
"""

__version__ = "0.1.0"
