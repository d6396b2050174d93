"""The MuJoCo Warp backend of the batched VecEnv (``backend="warp"``), on Warp's CPU device, against MuJoCo C.

Warp compiles its kernels on first use (about a minute for the five tasks on a 2-core machine, cached in
``~/.cache/warp`` afterwards), so these tests are few, use two or three worlds and a handful of steps. CI
installs the ``gpu`` extra and sets ``SB3_DNC_REQUIRE_WARP=1``, so there they run (a missing Warp fails);
elsewhere they are skipped, with the reason, when MuJoCo Warp is not installed.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first mujoco import

import mujoco
import numpy as np
import pytest
from dnc_envs import TASKS, make_batched_vec_env
from dnc_envs.warp_simulation import WarpSimulation
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dnc import DnC
from sb3_dnc.dnc.contexts import build_partition, restrict_to_contexts, unrestricted

if not os.environ.get("SB3_DNC_REQUIRE_WARP"):
    pytest.importorskip("mujoco_warp", reason='MuJoCo Warp is not installed: pip install "sb3-dnc[gpu]"')

pytestmark = pytest.mark.warp

IDS = list(TASKS)
# Tolerance of one control step, Warp (float32) against MuJoCo C (float64), from the same state and actions:
# float32 rounds a state entry by 6e-8 of its size; Warp's constraint solver stops at tolerance 1e-6 where C's
# stops at 1e-8, and the contact forces of a stiff contact turn that into velocity differences. Measured over
# the five tasks (three slots, three steps): at most 3e-5 (Stairs; a velocity in contact), 1e-5 relative.
# 1e-3 of an entry's size (at least 1e-3) leaves a margin of 30 and still fails on each wiring fault tried:
# the stairs' static geom poses not rewritten (terrain off by centimetres), no forward after the step
# (AntPosition, Catching: positions one substep old), the substep records in the wrong order (Picking,
# Lobbing: the finger reading).
RTOL = ATOL = 1e-3


def pair(env_id: str, n: int = 2, seed: int = 3, **env_kwargs):
    """The same task on MuJoCo C's batch and on MuJoCo Warp's CPU device, seeded alike."""
    kwargs = {"env_kwargs": env_kwargs} if env_kwargs else {}
    c = make_batched_vec_env(env_id, n, seed=seed, n_threads=1, **kwargs)
    w = make_batched_vec_env(env_id, n, seed=seed, backend="warp", device="cpu", **kwargs)
    return c, w


def step_both(c, w, actions: np.ndarray):
    c.step_async(actions)
    w.step_async(actions)
    return c.step_wait(), w.step_wait()


def assert_close(expected, got, what: str) -> None:
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL, err_msg=what)


def assert_close_infos(expected: list[dict], got: list[dict], what: str) -> None:
    for slot, (e, g) in enumerate(zip(expected, got)):
        assert e.keys() == g.keys(), (what, slot)
        for key, value in e.items():
            if key == "episode":  # VecMonitor's wall-clock time differs; returns and lengths must not
                assert_close([value["r"], value["l"]], [g[key]["r"], g[key]["l"]], f"{what} slot {slot} episode")
            elif isinstance(value, bool | np.bool_):
                assert value == g[key], (what, slot, key)
            else:
                assert_close(np.asarray(value, dtype=float), np.asarray(g[key], dtype=float), f"{what} slot {slot} {key}")


def lift_ant(c, w) -> None:
    """
    Put every slot's ant 0.3 m above its start (both backends alike), its feet off the floor.

    A foot on the floor can differ by design: where a capsule's axis is within 30 degrees of the floor's
    normal, MuJoCo Warp turns its contact frame to a fixed axis and MuJoCo C does not, and the friction
    pyramid's orientation then changes a sliding foot's force (docs: the table of differences). Off the
    floor the step still covers RK4, the goal's box-floor contacts, cfrc_ext and the contact sensor.
    """
    qpos, qvel = c.get_attr("init_qpos")[0].copy(), np.zeros(c.get_attr("model")[0].nv)
    qpos[2] += 0.3
    for venv in (c, w):
        venv.env_method("set_state", qpos, qvel)


@pytest.mark.parametrize("env_id", IDS)
def test_one_step_matches_mujoco(env_id):
    """From the same start states (Stairs: the same per-slot staircases), one step with the same actions."""
    c, w = pair(env_id)
    assert_close(c.reset(), w.reset(), "reset observation")
    assert_close_infos(c.reset_infos, w.reset_infos, "reset info")
    if env_id == "AntPosition-v0":
        lift_ant(c, w)
    actions = np.random.default_rng(0).uniform(-1, 1, (c.num_envs, *c.action_space.shape))
    (obs_c, rew_c, done_c, info_c), (obs_w, rew_w, done_w, info_w) = step_both(c, w, actions)
    assert_close(obs_c, obs_w, "observation")
    assert_close(rew_c, rew_w, "reward")
    np.testing.assert_array_equal(done_c, done_w)
    assert_close_infos(info_c, info_w, "info")
    # every field the task reads, also those that reach it only through a rule (Lobbing's and the Ant's contact
    # sensors: counts, so equal)
    sim_c, sim_w = c.unwrapped._sim, w.unwrapped._sim
    for name in sim_c.readout.fields:
        assert_close(sim_c.field(name), sim_w.field(name), name)


def first_episodes(venv, seed: int = 0) -> dict[str, np.ndarray]:
    """Return and length of every slot's first episode of uniform random actions (all slots from one generator)."""
    rng = np.random.default_rng(seed)
    venv.reset()
    returns, lengths = np.zeros(venv.num_envs), np.zeros(venv.num_envs)
    running = np.ones(venv.num_envs, dtype=bool)
    while running.any():
        actions = rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape))
        _, reward, dones, _ = venv.step(actions)
        returns += np.where(running, reward, 0.0)
        lengths += running
        running &= ~dones
    return {"return": returns, "length": lengths}


def test_random_episodes_agree():
    """
    AntPosition's random-action episodes on both backends: the same statistics within their sampling error.

    Single steps of a foot on the floor can differ (the contact-frame row of the docs' table), so whole
    episodes are compared as samples: 16 episodes of up to 200 steps, |mean difference| below 4 standard
    errors of the difference (two independent samples; these paired episodes vary less). A backend that
    let the ant fall, fly off or stand still would move the mean return or length by many standard errors.
    ``benchmarks/probe_warp.py`` runs the 200-episode comparison of every task.
    """
    c, w = pair("AntPosition-v0", n=16, seed=0)
    expected, got = first_episodes(c), first_episodes(w)
    for name, a in expected.items():
        b = got[name]
        se = np.hypot(a.std(ddof=1), b.std(ddof=1)) / np.sqrt(len(a))
        assert abs(b.mean() - a.mean()) < 4 * se + 1e-9, (name, a.mean(), b.mean(), se)


def test_vec_env_contract():
    """Autoreset, infos, env_method, VecNormalize and DnC's context restriction, as on MuJoCo C."""
    c, w = pair("Catching-v0", max_episode_steps=3)
    c_norm, w_norm = VecNormalize(c), VecNormalize(w)
    assert_close(c_norm.reset(), w_norm.reset(), "normalized reset")
    actions = np.random.default_rng(1).uniform(-1, 1, (3, c.num_envs, *c.action_space.shape))
    for k, action in enumerate(actions):
        (obs_c, rew_c, done_c, info_c), (obs_w, rew_w, done_w, info_w) = step_both(c_norm, w_norm, action)
        assert_close(obs_c, obs_w, f"normalized observation {k}")
        np.testing.assert_array_equal(done_c, done_w)
        assert_close_infos(info_c, info_w, f"info {k}")
    assert done_w.all() and all(info["TimeLimit.truncated"] and "terminal_observation" in info for info in info_w)
    assert [info["episode"]["l"] for info in info_w] == [3, 3]  # VecMonitor's episode statistics
    # single slots: a seeded reset and a written state
    (obs_c, info_c), = c.env_method("reset", seed=7, indices=[1])
    (obs_w, info_w), = w.env_method("reset", seed=7, indices=[1])
    assert_close(obs_c, obs_w, "env_method reset")
    qpos, qvel = c.get_attr("init_qpos")[0] + 0.01, np.full(c.get_attr("model")[0].nv, 0.1)
    c.env_method("set_state", qpos, qvel, indices=[0])
    w.env_method("set_state", qpos, qvel, indices=[0])
    (obs_c, *_), (obs_w, *_) = step_both(c, w, actions[0])
    assert_close(obs_c, obs_w, "a step after set_state")
    # DnC's restriction: rejection-sampled resets per slot, one partition for both
    partition = build_partition("grid", c, n_contexts=4, n_samples=50, seed=0)
    c.seed(5), w.seed(5)  # the partition's samples drew from c's generators only
    c_r, w_r = restrict_to_contexts(c, partition, [0, 3]), restrict_to_contexts(w, partition, [0, 3])
    obs_w = w_r.reset()
    assert_close(c_r.reset(), obs_w, "restricted reset")
    np.testing.assert_array_equal(partition(obs_w), [0, 3])


def test_dnc_trains_on_the_warp_backend():
    """DnC on a Warp VecEnv: the partition's samples, the context restriction, rollouts and VecMonitor."""
    venv = make_batched_vec_env("Stairs-v0", 4, seed=0, backend="warp", device="cpu")
    model = DnC("MlpPolicy", venv, n_steps=16, n_partition_samples=40, local_kwargs=dict(n_critic_updates=1),
                distillation_period=1, distillation_kwargs=dict(n_epochs=1), seed=0)
    assert isinstance(unrestricted(model.env)._sim, WarpSimulation)
    model.learn(64 * 2)
    assert len(model.ep_info_buffer) > 0  # Stairs' random walker falls within about 20 steps


def test_blowup_in_one_slot():
    """A huge velocity in one slot ends its episode as on MuJoCo C (MuJoCo C's bad-state test); the others go on."""
    c, w = pair("Catching-v0", n=3)
    c.reset(), w.reset()
    qpos, nv = c.get_attr("init_qpos")[0], c.get_attr("model")[0].nv
    for venv in (c, w):
        venv.env_method("set_state", qpos, np.full(nv, 1e12), indices=[1])  # finite in float32, beyond mjMAXVAL
    actions = np.random.default_rng(2).uniform(-1, 1, (2, c.num_envs, *c.action_space.shape))
    for k, action in enumerate(actions):
        (obs_c, rew_c, done_c, info_c), (obs_w, rew_w, done_w, info_w) = step_both(c, w, action)
        np.testing.assert_array_equal(done_w, [False, k == 0, False])
        np.testing.assert_array_equal(done_c, done_w)
        assert_close(obs_c, obs_w, f"observation {k}")
        assert_close_infos(info_c, info_w, f"info {k}")
    assert info_w[1]["physics_unstable"] is False  # a fresh episode after the blow-up


def test_render_slot_zero():
    """render() draws slot 0 as MuJoCo C's backend does: its staircase (all its per-slot fields) and its state."""
    c, w = pair("Stairs-v0")
    c.reset(), w.reset()
    frame_c, frame_w = c.render(), w.render()
    model_c, model_w = c.get_attr("model")[0], w.get_attr("model")[0]
    for name in ("geom_pos", "geom_size", "geom_rbound", "geom_aabb", "bvh_aabb"):
        np.testing.assert_array_equal(getattr(model_w, name), getattr(model_c, name), err_msg=name)
    assert frame_w.shape == frame_c.shape and frame_w.std() > 0
    assert np.abs(frame_w.astype(int) - frame_c.astype(int)).mean() < 0.5  # float32 positions: a few pixels


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"backend": "jax"}, "backend must be one of 'mujoco', 'warp'"),
        ({"backend": "warp", "device": "tpu"}, "device must be 'cpu' or 'cuda'"),
        ({"backend": "mujoco", "device": "cuda"}, "device='cuda' is a choice of backend='warp'"),
        ({"backend": "warp", "device": "cpu", "n_threads": 2}, "n_threads=2 sets MuJoCo C's thread pool"),
    ],
)
def test_bad_backend_options(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        make_batched_vec_env("Catching-v0", 2, **kwargs)


def test_cuda_device_this_machine_lacks():
    """A CUDA device beyond those Warp finds (every CUDA device here: there is no GPU) is refused, naming it."""
    import warp

    missing = f"cuda:{warp.get_cuda_device_count()}"
    with pytest.raises(ValueError, match=f"device='{missing}': Warp finds"):
        make_batched_vec_env("Catching-v0", 2, backend="warp", device=missing)
    if warp.get_cuda_device_count() == 0:
        with pytest.raises(ValueError, match="device='cuda': Warp finds 0 CUDA"):
            make_batched_vec_env("Catching-v0", 2, backend="warp")  # the default device


def test_missing_warp_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # as if not installed: importing it raises ImportError
    with pytest.raises(ImportError, match=r'pip install "sb3-dnc\[gpu\]"'):
        make_batched_vec_env("Catching-v0", 2, backend="warp", device="cpu")


def test_model_feature_warp_lacks():
    """A model feature MuJoCo Warp does not implement is a ValueError naming it, before any kernel is built."""
    import mujoco_warp
    from dnc_envs.warp_simulation import put_warp_model

    model = mujoco.MjModel.from_xml_string(  # MuJoCo Warp 4.0 has no PGS solver
        '<mujoco><option solver="PGS"/><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError, match="cannot simulate this task's model with these options: mjSOL_PGS") as error:
        put_warp_model(mujoco_warp, model)
    assert "backend='mujoco'" in str(error.value)


def test_rl_zoo3s_vec_env_class_steps_the_task_on_warp():
    """``batched_env: {backend: warp, ...}`` reaches the VecEnv that rl-zoo3's make_vec_env builds."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_dnc.zoo import batched_env_class

    venv = make_vec_env("Catching-v0", n_envs=2, seed=0,
                        vec_env_cls=batched_env_class({"backend": "warp", "device": "cpu"}, "Catching-v0"))
    assert isinstance(venv.venv._sim, WarpSimulation) and venv.num_envs == 2
    assert venv.reset().shape == (2, *venv.observation_space.shape)
    venv.close()
