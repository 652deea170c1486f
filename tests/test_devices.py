"""Process-level XLA settings and env-batch sharding over several (host) devices.

Device count is fixed when JAX starts, so the multi-device checks run a child process with
`XLA_FLAGS=--xla_force_host_platform_device_count=2`."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hrljax.runtime import DISABLED_PASSES, FAST_COMPILE_FLAG, describe_cpu, host_cpu, merged_flags

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_import_sets_the_xla_flag():
    out = subprocess.run([sys.executable, "-c", "import os, hrljax; print(os.environ['XLA_FLAGS'])"],
                         env={**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"},
                         capture_output=True, text=True, check=True).stdout
    assert "--xla_force_host_platform_device_count=2" in out
    assert f"--xla_disable_hlo_passes={DISABLED_PASSES[0]}" in out


@pytest.mark.parametrize("fast", ["0", "1"])
def test_fast_compile_adds_the_backend_optimisation_level(fast):
    env = {**os.environ, "HRLJAX_FAST_COMPILE": fast, "XLA_FLAGS": ""}
    out = subprocess.run([sys.executable, "-c", "import os, hrljax; print(os.environ['XLA_FLAGS'])"],
                         env=env, capture_output=True, text=True, check=True).stdout
    assert (FAST_COMPILE_FLAG in out) == (fast == "1")
    assert f"--xla_disable_hlo_passes={DISABLED_PASSES[0]}" in out


def test_opt_out_leaves_flags_alone():
    env = {**os.environ, "HRLJAX_XLA_DEFAULTS": "0", "XLA_FLAGS": "--foo"}
    out = subprocess.run([sys.executable, "-c", "import os, hrljax; print(os.environ['XLA_FLAGS'])"],
                         env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "--foo"


X86_CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
flags\t\t: fpu sse sse2 sse4_1 sse4_2 avx avx2 fma avx512f avx512bw avx512vl avx512_bf16 sha_ni

processor\t: 1
model name\t: another CPU
flags\t\t: sse2
"""


def test_describe_cpu_names_the_first_processor_and_its_vector_features():
    assert describe_cpu(X86_CPUINFO) == ("AMD EPYC (family 26, model 2): "
                                         "sse4_2 avx avx2 fma avx512f avx512bw avx512vl avx512_bf16")
    assert describe_cpu(X86_CPUINFO.replace(" avx512f avx512bw avx512vl avx512_bf16", "")).endswith(": sse4_2 avx avx2 fma")
    arm = "processor\t: 0\nBogoMIPS\t: 50.00\nFeatures\t: fp asimd evtstrm sve\nCPU implementer\t: 0x41\n"
    assert describe_cpu(arm) == "CPU implementer 0x41: asimd sve"
    assert describe_cpu("") == "unknown CPU: no listed vector features"


def test_runs_record_the_host_cpu():
    from hrljax.io.logging import code_fingerprint

    assert code_fingerprint()["cpu"] == host_cpu() and ": " in host_cpu()
    if pathlib.Path("/proc/cpuinfo").exists():
        assert host_cpu() == describe_cpu(pathlib.Path("/proc/cpuinfo").read_text())


def test_use_host_devices_gives_one_device_per_requested_core():
    code = textwrap.dedent("""
        import warnings, hrljax, jax
        from hrljax.runtime import use_host_devices
        assert use_host_devices(2) == 2
        print(len(jax.devices()))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import os; os.environ["XLA_FLAGS"] = os.environ["XLA_FLAGS"].replace(" --xla_force_host_platform_device_count=2", "")
            assert use_host_devices(3) == 2   # too late: the backend runs with 2
        print(any("after JAX started" in str(w.message) for w in caught))
    """)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == ["2", "True"]


def test_merged_flags_keeps_existing_disabled_passes():
    assert merged_flags("") == f"--xla_disable_hlo_passes={DISABLED_PASSES[0]}"
    merged = merged_flags("--a=1 --xla_disable_hlo_passes=x,y --b")
    assert merged == f"--a=1 --xla_disable_hlo_passes=x,y,{DISABLED_PASSES[0]} --b"
    assert merged_flags(merged) == merged


CHILD = textwrap.dedent("""
    import json, sys, warnings
    import jax, jax.numpy as jnp, numpy as np
    import hrljax
    from hrljax.agents.ppo import PPOConfig, make_train

    out = {"devices": len(jax.devices())}
    env = hrljax.make("point_maze")
    stack = hrljax.wrap(env, batch_size=4)
    state = jax.jit(stack.reset)(jax.random.PRNGKey(0))
    step = jax.jit(stack.step)
    state = step(state, jnp.ones((4, 2)) * 0.5)
    out["obs_devices"] = len(state.obs.sharding.device_set)
    out["qpos_shards"] = [list(s.data.shape) for s in state.data.qpos.addressable_shards]
    out["obs"] = np.asarray(state.obs).tolist()

    # auto-resets of a seed-vmapped batch (each device steps its slice: VmapWrapper.step); the
    # wrappers' work, so on a pure-JAX env (a second MJX program cost ~20 s per child)
    from hrljax.batching import SEED_AXIS
    short = hrljax.wrap(hrljax.make("mountain_car_continuous"), episode_length=7, batch_size=4)

    def rollout(key):
        def body(s, k):
            s = short.step(s, jax.random.uniform(k, (4, 1), minval=-1, maxval=1))
            return s, (s.obs, s.done)
        return jax.lax.scan(body, short.reset(key), jax.random.split(key, 20))[1]

    obs, done = jax.jit(jax.vmap(rollout, axis_name=SEED_AXIS))(jax.random.split(jax.random.PRNGKey(2), 2))
    out["seeded_obs"], out["seeded_dones"] = np.asarray(obs).tolist(), float(np.asarray(done).sum())

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hrljax.wrap(env, batch_size=3)
    out["warned"] = [str(w.message) for w in caught]

    cfg = PPOConfig(num_envs=4, num_steps=8, num_minibatches=2, update_epochs=1, total_steps=64,
                    chunk_steps=32, actor_hidden=(8,), critic_hidden=(8,))
    trainer = make_train(cfg, hrljax.make("mountain_car_continuous"))
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(1))
    out["actor"] = [np.asarray(x).ravel().tolist() for x in jax.tree.leaves(ts.actor)]
    print("RESULT" + json.dumps(out))
""")


def _child(devices: int) -> dict:
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"}
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    return json.loads(line[len("RESULT"):])


@pytest.fixture(scope="module")
def runs():
    return _child(1), _child(2)


@pytest.mark.slow  # two child processes with their own XLA devices (~30 s)
def test_env_batch_is_split_over_two_devices(runs):
    one, two = runs
    assert one["devices"] == 1 and two["devices"] == 2
    assert one["obs_devices"] == 1
    assert two["obs_devices"] == 2
    assert [shape[0] for shape in two["qpos_shards"]] == [2, 2]  # 4 envs, 2 per device


@pytest.mark.slow  # two child processes with their own XLA devices (~30 s)
def test_sharded_run_matches_single_device(runs):
    one, two = runs
    np.testing.assert_allclose(two["obs"], one["obs"], rtol=1e-5, atol=1e-6)
    for a, b in zip(one["actor"], two["actor"]):
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5)


@pytest.mark.slow  # two child processes with their own XLA devices (~30 s)
def test_seed_vmapped_auto_resets_match_single_device(runs):
    one, two = runs
    assert one["seeded_dones"] == two["seeded_dones"] == 2 * 4 * 2  # 2 seeds × 4 envs × 2 time limits
    np.testing.assert_allclose(two["seeded_obs"], one["seeded_obs"], rtol=1e-5, atol=1e-6)


@pytest.mark.slow  # two child processes with their own XLA devices (~30 s)
def test_indivisible_batch_warns(runs):
    one, two = runs
    assert one["warned"] == []
    assert any("batch_size=3" in w and "2 devices" in w for w in two["warned"])
