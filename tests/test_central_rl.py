"""The central policy's RL step (``central_rl``) collects its rollouts through DnC's one rollout loop: callbacks see
its steps, its episodes reach the episode statistics, and a callback can stop training during them."""

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from tests.point_env import PointGoalEnv

SMALL = dict(n_steps=20, n_partition_samples=200, distillation_period=1, central_rl={"n_steps": 10},
             local_kwargs=dict(n_critic_updates=1), policy_kwargs=dict(net_arch=[8]), seed=0)


class Count(BaseCallback):
    """Counts on_step calls and rollout starts; stops training at its ``stop_at``-th step."""

    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.steps, self.rollouts, self.stop_at = 0, 0, stop_at

    def _on_rollout_start(self) -> None:
        self.rollouts += 1

    def _on_step(self) -> bool:
        self.steps += 1
        return self.stop_at is None or self.steps < self.stop_at


def test_callbacks_and_episode_statistics_see_the_central_rollouts():
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), **SMALL)
    assert model.samples_per_iteration == 4 * (20 + 10)
    count = Count()
    model.learn(2 * model.samples_per_iteration, callback=count)
    # per iteration: 20 steps of the locals' rollouts and 10 of the central policy's, each a rollout of its own
    assert count.steps == 2 * 30 and count.rollouts == 2 * 2 and model.num_timesteps == 2 * 120
    # episodes of 20 steps: the locals' 2 x 20 steps end 8 of them; the central's 10-step rollouts, started anew, none
    assert len(model.ep_info_buffer) == 8
    assert sum(len(learner.ep_info_buffer) for learner in model.learners) == 8


def test_a_callback_stops_training_during_the_central_rollouts():
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), **SMALL)
    count = Count(stop_at=25)  # the 5th step of the first central rollout
    model.learn(3 * model.samples_per_iteration, callback=count)
    assert count.steps == 25 and model.num_timesteps == 25 * 4
    assert model.central_step.learner._n_updates == 0  # the interrupted rollout was not trained on
