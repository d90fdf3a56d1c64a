"""Stage II training (``fitrl train``): config (:mod:`.config`), factories (:mod:`.factory`) wired into a
:class:`~.trainer.Trainer` (:mod:`.build`), the learner's device (:mod:`.device`), one gradient step
(:mod:`.update`), the loop (:mod:`.loop`),
the actor average (:mod:`.averaging`), evaluation (:mod:`.evaluator`), checkpoints (:mod:`.checkpoint`,
:mod:`.state`), logs (:mod:`.metrics`, :mod:`.logs`), run folders and the entry point (:mod:`.run`)."""

from fitrl.training.loop import train
from fitrl.training.run import new_run, resume_run, run_train

__all__ = ["new_run", "resume_run", "run_train", "train"]
