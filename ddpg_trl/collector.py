"""The default collector: TorchRL's single-process ``Collector`` whose ``state_dict`` also holds the step it
is on, so that a resumed run continues its episode exactly.

TorchRL's own ``state_dict`` holds the collector's counters, not the current observation or the exploration
noise's state, which live in the tensordict it steps with: a collector restored from it starts a new episode.
Any TorchRL collector works with the trainer (see ``docs/components.md``); this one adds exact resume.
"""

from __future__ import annotations

from collections import OrderedDict

from tensordict import TensorDict
from torchrl.collectors import Collector

from ddpg_trl.learner import COMPILE_KWARGS, SkipGuardsAfterWarmup

STEP_KEY = "current_step"


class ResumableCollector(Collector):
    """``torchrl.collectors.Collector`` with the current step (observation, noise state, episode counters)
    in :meth:`state_dict`.

    Takes the same arguments as ``Collector``. The environment's simulator state is not in here: the trainer
    restores it into the env it built and passed as ``create_env_fn``. ``compile_policy=True`` compiles the
    policy with the learner's settings (``COMPILE_KWARGS``): its exploration noise is then the noise the eager
    policy would draw. A compiled policy stops checking torch.compile's guards once warmed up on the steps'
    layout (:class:`~ddpg_trl.learner.SkipGuardsAfterWarmup`), unless ``skip_guards=False``.

    Example:
        >>> collector = ResumableCollector(env, policy, frames_per_batch=10, total_frames=100)  # doctest: +SKIP
        >>> state = collector.state_dict()       # doctest: +SKIP
        >>> collector.load_state_dict(state)     # doctest: +SKIP
    """

    resumes_mid_episode = True  # the trainer reads this to tell the user whether an episode is cut on resume

    def __init__(self, *args, compile_policy: bool | dict | None = None, skip_guards: bool = True,
                 **kwargs) -> None:
        self.skip_guards = skip_guards  # read when the parent compiles the policy, in its __init__ or later
        super().__init__(*args, compile_policy=COMPILE_KWARGS if compile_policy is True else compile_policy,
                         **kwargs)

    def _compile_wrapped_policy(self, policy):
        compiled = super()._compile_wrapped_policy(policy)
        if self.compiled_policy and not self.cudagraphed_policy and self.skip_guards:
            return SkipGuardsAfterWarmup(compiled)  # each step's call checks its guards otherwise
        return compiled

    def state_dict(self) -> OrderedDict:
        state = super().state_dict()
        state[STEP_KEY] = self._carrier.to_dict()
        return state

    def load_state_dict(self, state_dict: OrderedDict, **kwargs) -> None:
        state = OrderedDict(state_dict)
        step = state.pop(STEP_KEY, None)
        super().load_state_dict(state, **kwargs)
        if step is not None:  # after the parent's load, which gives the carrier a fresh trajectory id
            self._carrier.update(TensorDict(step, batch_size=self._carrier.batch_size))
