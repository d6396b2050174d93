#!/usr/bin/env bash
# Checks setup.cfg's install_requires lower bounds: makes a fresh venv, installs the LOWEST version that each
# bound allows (``name>=X`` -> ``name==X``), installs the project with --no-deps on top, and smoke-tests it:
# imports, the five tasks (gymnasium.make and make_batched_vec_env, 20 steps each), a short DnC run on
# Pendulum-v1, and the rl-zoo3 modules (sb3_dnc.train, sb3_dnc.zoo). Prints one PASS/FAIL line per check.
#
#   bash benchmarks/check_lower_bounds.sh            # venv in /tmp/sb3-dnc-lower-bounds, logs beside it
#   VENV=/tmp/lb PYTHON=python3.11 bash benchmarks/check_lower_bounds.sh
#
# torch is not pinned to its lower bound: the venv gets torch==$TORCH (default 2.13.0, the CPU wheel the build
# machines have), so the torch bound is not checked by this script. Transitive dependencies resolve to the
# newest versions the pins allow, as a user's install would. Each pip step writes its own log in $LOGS.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${VENV:-/tmp/sb3-dnc-lower-bounds}
LOGS=${LOGS:-$VENV.logs}
TORCH=${TORCH:-2.13.0}
PYTHON=${PYTHON:-python3}
export MUJOCO_GL=${MUJOCO_GL:-egl}

rm -rf "$VENV" "$LOGS"
mkdir -p "$LOGS"
echo "venv: $VENV   logs: $LOGS   project: $ROOT"

# the lowest allowed versions, from setup.cfg (torch replaced by $TORCH)
"$PYTHON" - "$ROOT/setup.cfg" "$TORCH" > "$LOGS/lowest.txt" <<'EOF'
import configparser, re, sys
cfg = configparser.ConfigParser()
cfg.read(sys.argv[1])
for line in cfg["options"]["install_requires"].strip().splitlines():
    req = line.split("#")[0].strip()
    if not req:
        continue
    m = re.fullmatch(r"([A-Za-z0-9_.\-\[\]]+)\s*>=\s*([0-9][^,;\s]*)\s*(,.*)?", req)
    if m is None:
        sys.exit(f"no lower bound to check in {req!r}")
    name, low = m.group(1), m.group(2)
    print(f"torch=={sys.argv[2]}" if name == "torch" else f"{name}=={low}")
EOF
echo "lowest versions (torch: $TORCH, its bound not checked):"
sed 's/^/  /' "$LOGS/lowest.txt"

step() {  # step NAME CMD...: runs a pip step into $LOGS/NAME.log, stops the check if it fails
    local name=$1; shift
    if "$@" > "$LOGS/$name.log" 2>&1; then
        echo "PASS pip step $name"
    else
        echo "FAIL pip step $name (see $LOGS/$name.log):"; tail -n 25 "$LOGS/$name.log"; exit 1
    fi
}

"$PYTHON" -m venv "$VENV"
PIP=("$VENV/bin/python" -m pip)
step 1-torch "${PIP[@]}" install "torch==$TORCH"
mapfile -t PINS < "$LOGS/lowest.txt"
step 2-lowest "${PIP[@]}" install -c "$LOGS/lowest.txt" "${PINS[@]}"
# gymnasium's MuJoCo envs import imageio (its extra gymnasium[mujoco]); where setup.cfg's requirements do not
# bring it, the check says so and installs it (newest), so that the tasks can be made at all
if ! "$VENV/bin/python" -c "import imageio" 2>/dev/null; then
    echo "WARN setup.cfg's requirements do not install imageio, which gymnasium.envs.mujoco imports" \
         "(declare gymnasium[mujoco]); installed here to check the rest"
    step 2b-imageio "${PIP[@]}" install -c "$LOGS/lowest.txt" imageio
fi
step 3-project "${PIP[@]}" install --no-deps -e "$ROOT"
step 4-pip-check "${PIP[@]}" check
"${PIP[@]}" freeze > "$LOGS/freeze.txt" 2>&1

cd "$LOGS"  # run outside the repository, so the installed package is imported (MUJOCO_LOG.TXT lands here)
"$VENV/bin/python" - "$LOGS/lowest.txt" <<'EOF' 2>&1 | tee "$LOGS/checks.log"
import sys
import traceback
from importlib.metadata import version

results = []


def check(name, fn):
    try:
        fn()
    except Exception:
        traceback.print_exc()
        results.append((name, False))
        print(f"FAIL {name}", flush=True)
    else:
        results.append((name, True))
        print(f"PASS {name}", flush=True)


def installed_versions():
    from pip._vendor.packaging.version import Version

    for line in open(sys.argv[1]):
        name, want = line.strip().split("==")
        have = version(name.split("[")[0])
        if Version(Version(have).base_version) != Version(want):
            raise RuntimeError(f"{name}: {have} installed, {want} wanted")
        print(f"  {name.split('[')[0]}=={have}")


check("installed versions are the lowest", installed_versions)

mods = {}


def imports():
    import dnc_envs
    import gymnasium
    import numpy
    import sb3_dnc

    mods.update(gymnasium=gymnasium, numpy=numpy, dnc_envs=dnc_envs, sb3_dnc=sb3_dnc)


check("import sb3_dnc, dnc_envs", imports)
TASKS = ["Picking-v0", "Lobbing-v0", "Catching-v0", "AntPosition-v0", "Stairs-v0"]


def gym_steps(task):
    env = mods["gymnasium"].make(task)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(20):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert mods["numpy"].isfinite(reward)
        if terminated or truncated:
            env.reset()
    env.close()


def batched_steps(task):
    venv = mods["dnc_envs"].make_batched_vec_env(task, 2, seed=0)
    venv.reset()
    for _ in range(20):
        actions = mods["numpy"].stack([venv.action_space.sample() for _ in range(venv.num_envs)])
        _, rewards, _, _ = venv.step(actions)
        assert mods["numpy"].isfinite(rewards).all()
    venv.close()


for task in TASKS:
    check(f"gymnasium.make({task!r}), 20 steps", lambda task=task: gym_steps(task))
    check(f"make_batched_vec_env({task!r}, 2), 20 steps", lambda task=task: batched_steps(task))


def dnc_learn():
    model = mods["sb3_dnc"].DnC("Pendulum-v1", n_contexts=2, n_steps=8, n_partition_samples=20, seed=0)
    model.learn(32)


check('DnC("Pendulum-v1", n_contexts=2, n_steps=8, n_partition_samples=20).learn(32)', dnc_learn)


def zoo_imports():
    import sb3_dnc.train  # noqa: F401
    import sb3_dnc.zoo  # noqa: F401


check("import sb3_dnc.train, sb3_dnc.zoo (rl-zoo3)", zoo_imports)

passed = sum(ok for _, ok in results)
print(f"{passed} passed, {len(results) - passed} failed")
sys.exit(0 if passed == len(results) else 1)
EOF
