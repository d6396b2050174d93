"""What holding the box and throwing it are worth on Lobbing-v0, under the two readings of the horizon.

Usage::

    python benchmarks/horizon_lobbing.py [--episodes 10] [--gamma 0.99] [--search 1000]

Two scripted policies (no learning) play seeded episodes of ``Lobbing-v0`` (episode ``i`` resets with seed
``i``, which draws the goal; the box always starts at (0.6, 0.2)):

* **hold**: grasp the box from above, lift it and hold it until the 50-step horizon;
* **throw**: the same grasp and lift, then a swing towards a target arm pose with the fingers opening on a
  chosen step. The swing's parameters (target pose, steps held before it, the release step) are found for
  each episode's goal by a seeded cross-entropy search over simulated episodes (rounds of 40, the 8
  closest landings giving the next round's mean and spread) until the box lands within 10 cm of the goal
  (the landing reward's 40) or the search runs out. The throw is an open-loop script for one goal, not a
  policy that generalises.

Both use the same controller: joint targets from a least-squares inverse kinematics of the finger centre
(hand pointing down), tracked by computed torque (``M(q) (w^2 (q* - q) - 2 w q')`` plus MuJoCo's bias
forces) and clipped to the motors' [-1, 1]; the finger command is -1 (open) or +1 (close).

Printed per policy, over the episodes: the undiscounted return (Table 1's figure), the discounted return
from the start when the horizon ends the episode (``sum gamma^t r_t``: ``horizon=50``, rllab), and the
discounted value at the start when the horizon truncates it and the learner bootstraps (SB3 at
``TimeLimit``): the same plus ``gamma^T V(s_T)`` for an episode still running at ``T = 50``, with
``V(s_T) = r_hold / (1 - gamma)`` for continuing to hold, ``r_hold`` the reward of its last step. A landed
throw ends the episode (terminated), so nothing is added to it. The episode's end flags are read from
``gymnasium.make("Lobbing-v0")`` and ``gymnasium.make("Lobbing-v0", horizon=50)``. The figures are in
``docs/environments_jaco.rst``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field

import dnc_envs  # noqa: F401  (registers the tasks)
import gymnasium as gym
import mujoco
import numpy as np
from dnc_envs import TASKS
from dnc_envs.jaco_model import FINGER_BODIES
from dnc_envs.lobbing import LANDING_REWARD, ON_TARGET
from scipy.optimize import least_squares

TASK = "Lobbing-v0"
HORIZON = TASKS[TASK][1]
OPEN, CLOSE = -1.0, 1.0
#: finger-centre targets (m): above the box, then around it (fingertips 1 cm over the ground)
APPROACH_HEIGHT, GRASP_HEIGHT = 0.16, 0.06
#: where the hand lifts the box to (out of reach: the arm stops short, the box about 0.46 m high)
LIFT_TARGET = (0.45, 0.2, 0.9)
#: the grasp: (steps, steps over which the target moves) to above the box, down to it, closing
GRASP_PHASES = ((8, 8), (8, 8), (4, 4))
LIFT_RAMP = 6
TRACK_RATE, THROW_RATE = 10.0, 30.0  # rad/s: the controller's natural frequency while holding and swinging


class ScriptedArm:
    """
    Inverse kinematics and a computed-torque controller for the Jaco arm of a Lobbing env.

    :param env: the unwrapped Lobbing env the arm acts in
    """

    def __init__(self, env: gym.Env) -> None:
        self.env, self.model, self.data = env, env.model, env.data
        self.fingers = [self.model.body(name).id for name in FINGER_BODIES]
        self.hand = self.model.body("jaco_link_hand").id
        self.low, self.high = self.model.jnt_range[:6].T.copy()
        self.gear = self.model.actuator_gear[:, 0].copy()
        self._scratch = mujoco.MjData(self.model)
        self._mass = np.zeros((self.model.nv, self.model.nv))

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Finger centre (open fingers) and hand orientation at arm angles ``q``."""
        scratch = self._scratch
        scratch.qpos[:] = self.data.qpos
        scratch.qpos[:6], scratch.qpos[6:9] = q, 0.0
        mujoco.mj_kinematics(self.model, scratch)
        mujoco.mj_comPos(self.model, scratch)
        return scratch.xipos[self.fingers].mean(axis=0), scratch.xmat[self.hand].reshape(3, 3)

    def solve(self, target: np.ndarray, start: np.ndarray, weight: float = 0.5, restarts: int = 10) -> np.ndarray:
        """
        Arm angles putting the finger centre at ``target`` with the hand pointing down and square to the box.

        :param target: finger centre (m)
        :param start: first initial guess
        :param weight: weight of the orientation residuals against the position's (m)
        :param restarts: further initial guesses, seeded
        """

        def residual(q: np.ndarray) -> np.ndarray:
            centre, rotation = self.forward(q)
            # hand z up (the fingers point down), hand x in the world x-z plane (the fingers close along x)
            return np.concatenate((centre - target, weight * (rotation[:, 2] - (0.0, 0.0, 1.0)), [weight * rotation[1, 0]]))

        guesses = [start] + list(np.random.default_rng(0).uniform(self.low, self.high, (restarts, 6)))
        fits = [least_squares(residual, np.clip(g, self.low, self.high), bounds=(self.low, self.high)) for g in guesses]
        return min(fits, key=lambda fit: fit.cost).x

    def action(self, q_target: np.ndarray, finger: float, rate: float) -> np.ndarray:
        """Computed torque towards ``q_target`` (critically damped at ``rate``), clipped to the motors' range."""
        q, v = self.data.qpos[:6], self.data.qvel[:6]
        mujoco.mj_fullM(self.model, self.data, self._mass)
        torque = self._mass[:6, :6] @ (rate**2 * (q_target - q) - 2.0 * rate * v) + self.data.qfrc_bias[:6]
        return np.append(np.clip(torque / self.gear[:6], -1.0, 1.0), finger)


@dataclass
class Episode:
    """One scripted episode: per-step rewards and how it ended."""

    rewards: list[float] = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False
    landing: float = 0.0
    distance: float = float("nan")

    def discounted(self, gamma: float) -> float:
        """``sum_t gamma^t r_t``, t from 0."""
        return float(np.sum(np.power(gamma, np.arange(len(self.rewards))) * self.rewards))

    def bootstrapped(self, gamma: float) -> float:
        """The discounted return plus, for an episode still running at the horizon, ``gamma^T r_T / (1 - gamma)``."""
        if self.terminated and not self.truncated:
            return self.discounted(gamma)
        return self.discounted(gamma) + gamma ** len(self.rewards) * self.rewards[-1] / (1.0 - gamma)


class Script:
    """
    The grasp, hold and throw of one Gymnasium env.

    :param env_kwargs: arguments of ``gymnasium.make("Lobbing-v0", ...)``
    """

    def __init__(self, **env_kwargs) -> None:
        self.env = gym.make(TASK, **env_kwargs)
        self.arm = ScriptedArm(self.env.unwrapped)
        self.env.reset(seed=0)
        box = self.env.unwrapped.object_position
        start = self.arm.data.qpos[:6].copy()
        above = self.arm.solve(box + (0.0, 0.0, APPROACH_HEIGHT - box[2]), start)
        around = self.arm.solve(box + (0.0, 0.0, GRASP_HEIGHT - box[2]), above)
        self.lifted = self.arm.solve(np.array(LIFT_TARGET), around)
        self.grasp = [(above, OPEN), (around, OPEN), (around, CLOSE)]

    def play(self, seed: int, hold_steps: int = HORIZON, throw: tuple[np.ndarray, int] | None = None) -> Episode:
        """
        One episode: grasp, lift and hold for ``hold_steps`` steps, then throw (if given) until the end.

        :param seed: the reset's seed
        :param hold_steps: steps from the start of the lift to the swing
        :param throw: the swing's target arm angles and the number of swing steps before the fingers open
        """
        env, arm, episode = self.env, self.arm, Episode()
        env.reset(seed=seed)
        previous = arm.data.qpos[:6].copy()
        plan = [(q, finger, steps, ramp) for (q, finger), (steps, ramp) in zip(self.grasp, GRASP_PHASES)]
        plan.append((self.lifted, CLOSE, hold_steps, LIFT_RAMP))
        actions = []
        for target, finger, steps, ramp in plan:
            actions += [(previous + min(1.0, (k + 1) / ramp) * (target - previous), finger, TRACK_RATE) for k in range(steps)]
            previous = target
        if throw is not None:
            swing, release = throw
            actions += [(swing, CLOSE if k < release else OPEN, THROW_RATE) for k in range(HORIZON)]
        for target, finger, rate in actions:
            _, reward, terminated, truncated, info = env.step(arm.action(target, finger, rate))
            episode.rewards.append(float(reward))
            if terminated or truncated:
                episode.terminated, episode.truncated = terminated, truncated
                episode.landing, episode.distance = info["reward_landing"], info["distance_to_target"]
                break
        return episode

    def search_throw(self, seed: int, samples: int, population: int = 40, elites: int = 8) -> tuple[Episode, int] | None:
        """
        A throw landing within 10 cm of this episode's goal, by the cross-entropy method over the swing's
        parameters (target arm angles, release step, steps held before the swing), scored by the landing's
        distance to the goal.

        :param seed: the episode's seed
        :param samples: simulated episodes at most
        :param population: episodes per round
        :param elites: the best episodes of a round, whose mean and spread the next round samples from
        :return: the first episode landing on target and the number of episodes simulated, or None
        """
        rng = np.random.default_rng(1000 + seed)
        low = np.concatenate((self.arm.low, [1.0, 1.0]))
        high = np.concatenate((self.arm.high, [8.0, 10.0]))
        mean, spread = (low + high) / 2, (high - low) / 2
        simulated = 0
        while simulated < samples:
            candidates = np.clip(mean + spread * rng.standard_normal((population, len(low))), low, high)
            scores = np.empty(population)
            for i, params in enumerate(candidates):
                episode = self.play(seed, hold_steps=int(round(params[7])), throw=(params[:6], int(round(params[6]))))
                simulated += 1
                if episode.landing == LANDING_REWARD:
                    return episode, simulated
                scores[i] = episode.distance if episode.landing > 0 else np.inf  # no landing: the worst score
            best = candidates[np.argsort(scores)[:elites]]
            # a floor on the spread keeps the search from collapsing onto a near miss
            mean, spread = best.mean(axis=0), best.std(axis=0) + 0.02 * (high - low)
        return None


def summary(label: str, episodes: list[Episode], gamma: float) -> str:
    """A table row: means (and standard deviations) over the episodes."""

    def cell(values: list[float]) -> str:
        return f"{np.mean(values):8.2f} ({np.std(values):5.2f})"

    lengths = [len(e.rewards) for e in episodes]
    return (
        f"{label:<8} {len(episodes):3d} {np.mean(lengths):6.1f} {cell([sum(e.rewards) for e in episodes])} "
        f"{cell([e.discounted(gamma) for e in episodes])} {cell([e.bootstrapped(gamma) for e in episodes])}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="seeded episodes per policy")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount of the discounted figures")
    parser.add_argument("--search", type=int, default=1000, help="simulated episodes per throw search at most")
    args = parser.parse_args()
    gamma, start = args.gamma, time.time()

    truncating, terminating = Script(), Script(horizon=HORIZON)
    holds = [truncating.play(seed) for seed in range(args.episodes)]
    held = [e for e in holds if not e.terminated]  # a dropped box ends the episode (a landing) before the horizon
    ends = terminating.play(0)
    throws, tries = [], []
    for seed in range(args.episodes):
        found = truncating.search_throw(seed, args.search)
        if found is not None:
            throws.append(found[0])
            tries.append(found[1])

    print(f"Lobbing-v0, {args.episodes} seeded episodes, horizon {HORIZON}, gamma {gamma}; {time.time() - start:.0f} s")
    print(f"hold: {len(held)} of {len(holds)} episodes held the box to the horizon; last step's flags "
          f"(terminated, truncated): default {holds[0].terminated, holds[0].truncated}, horizon={HORIZON} "
          f"{ends.terminated, ends.truncated}")
    print(f"throw: landed within {ON_TARGET} m on {len(throws)} of {args.episodes} goals "
          f"(search: {np.mean(tries) if tries else float('nan'):.0f} simulated episodes on average, at most {args.search})")
    print(f"\n{'policy':<8} {'n':>3} {'length':>6} {'return (sd)':>17} {'G, horizon ends':>17} {'G + bootstrap':>17}")
    for label, episodes in (("hold", held), ("throw", throws)):
        if episodes:
            print(summary(label, episodes, gamma))
    print(f"\nG: sum_t {gamma}^t r_t from the start; bootstrap: + {gamma}^T r_hold / (1 - {gamma}) where the horizon "
          "truncates an episode still holding (r_hold = its last step's reward); a landed throw terminates.")
    if throws:
        steps = [len(e.rewards) for e in throws]
        before = [sum(e.rewards) - e.landing for e in throws]
        print(f"throw: lands on step {np.mean(steps):.1f} on average ({min(steps)}-{max(steps)}), after a holding reward "
              f"of {np.mean(before):.2f} ({min(before):.2f}-{max(before):.2f}), then {LANDING_REWARD:.0f} once")
    if held:
        r_hold = float(np.mean([e.rewards[-1] for e in held]))
        print(f"hold: undiscounted returns {min(sum(e.rewards) for e in held):.3f}-{max(sum(e.rewards) for e in held):.3f}; "
              f"last step's reward r_hold = {r_hold:.3f} (the box {r_hold / 5:.3f} m high)")
        print(f"continuing to hold from the horizon is worth r_hold / (1 - gamma) = {r_hold / (1 - gamma):.1f}, "
              f"discounted to the start gamma^{HORIZON} x that = {gamma ** HORIZON * r_hold / (1 - gamma):.1f}; "
              f"a landing is worth {LANDING_REWARD:.0f} once")
    # computed, not measured: the bootstrap of a hold alone matches a landing on target at step 0 when
    # gamma^T r / (1 - gamma) = 40, and a hold scores 5 z per step at height z
    break_even = LANDING_REWARD * (1 - gamma) / gamma**HORIZON
    print(f"computed: under bootstrapping a box still held at the horizon with r_hold > 40 (1 - gamma) / gamma^{HORIZON} = "
          f"{break_even:.3f} per step (held above {break_even / 5:.3f} m) is worth more than any landing, "
          "whatever came before")
    if held and throws:
        # a hold of r per step from the scripted hold's first rewarded step k on, against the measured throw
        k = int(np.argmax(np.array(held[0].rewards) > 0))
        target = float(np.mean([e.discounted(gamma) for e in throws]))
        terminating_r = target * (1 - gamma) / (gamma**k - gamma**HORIZON)
        bootstrapped_r = target * (1 - gamma) / gamma**k
        print(f"computed: to match the throw's {target:.2f}, a constant hold from step {k} on needs r > {terminating_r:.3f} "
              f"per step (box above {terminating_r / 5:.3f} m) when the horizon ends the episode, r > "
              f"{bootstrapped_r:.3f} ({bootstrapped_r / 5:.3f} m) when the learner bootstraps")


if __name__ == "__main__":
    main()
