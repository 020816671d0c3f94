"""The layers of the package (README "Layout"): what `import lathe_env` and one env step pull in."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("matplotlib", "torch", "stable_baselines3", "sb3_contrib", "rl_zoo3", "optuna", "tensorboard")


def test_import_and_one_env_step_load_no_heavy_extra() -> None:
    # a fresh interpreter: this test process has imported everything already
    code = (
        "import json, sys\n"
        "import gymnasium as gym, numpy as np\n"
        "import lathe_env\n"
        "env = gym.make('lathe_env/TurningRandom-v0')\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros(1, np.float32))\n"
        "venv = lathe_env.TurningVectorEnv(4)\n"
        "venv.reset(seed=0)\n"
        "venv.step(np.zeros((4, 1), np.float32))\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_stability_facade_is_the_analysis_and_the_maps() -> None:
    # the public API names lathe_env.stability; its functions are the layers' own objects, not copies
    from lathe_env import stability
    from lathe_env.analysis import frequency, semidiscretisation
    from lathe_env.evaluation import metrics, stability_maps

    assert stability.lobes is frequency.lobes and stability.b_lim is frequency.b_lim
    assert stability.sd_b_lim is semidiscretisation.sd_b_lim
    assert stability.stability_map is stability_maps.stability_map
    assert stability.growth_rate is metrics.growth_rate
