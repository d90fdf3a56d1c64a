"""``fitrl train`` internals: factories (:mod:`.factory`), the loop (:mod:`.loop`), one gradient step
(:mod:`.update`), task schedule and warm-up policy (:mod:`.schedule`), checkpoints (:mod:`.checkpoint`)
and logs (:mod:`.logs`)."""

from fitrl.training.loop import new_run, resume_run, train

__all__ = ["new_run", "resume_run", "train"]
