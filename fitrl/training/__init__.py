"""``fitrl train`` internals: factories (:mod:`.factory`), the loop (:mod:`.loop`), one gradient step
(:mod:`.update`), task schedule and collection policy (:mod:`.schedule`), the two-phase warm-up
behaviour (:mod:`.warmup`), the actor average (:mod:`.averaging`), checkpoints (:mod:`.checkpoint`)
and logs (:mod:`.logs`)."""

from fitrl.training.loop import new_run, resume_run, train
from fitrl.training.warmup import TwoPhaseWarmup

__all__ = ["TwoPhaseWarmup", "new_run", "resume_run", "train"]
