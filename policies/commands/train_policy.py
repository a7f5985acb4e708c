"""``fdn train-policy``: train an SB3 agent on a force task with or without a wrench estimate in its observation.

    fdn train-policy --algo ppo|sac --obs fdn|sensor|delayed|proprio --steps N --seed K --out DIR
                     [--env ID] [--env-kwargs JSON] [--source-kwargs JSON] [--conf-file YAML] [--n-envs N]
                     [--vec-env subproc|dummy]
                     [--eval-freq N] [--eval-episodes N] [--episodes N] [--no-progress]
                     [--teacher sensor [--teacher-until 0.5] [--teacher-schedule linear|step]
                      [--student-std own|zero] [--handover-lr FACTOR]] [--no-wrench-std]

Hyperparameters come from the RL-Zoo-style YAML (default: the shipped configs/policy/<algo>.yaml, keyed by env
id). Writes the model, the VecNormalize statistics, TensorBoard logs, Monitor files, the EvalCallback results and
a learning-curve PNG into DIR, then (unless --episodes 0) the seeded evaluation table of fdn eval-policy
(eval.md / eval.csv). ``--teacher sensor`` trains a sensorless policy (e.g. ``--obs fdn``) with a privileged-teacher
curriculum: the training envs serve the sensor's wrench instead of the estimate in a share of the episodes that falls
linearly from 1 to 0 at ``--teacher-until`` of the steps (policies.teacher_curriculum; ``--teacher-schedule step``:
the sensor serves every episode until then, the estimate every one after); evaluation is on --obs alone.
``--student-std zero`` serves wrench_std = 0 in the estimate's episodes and in every evaluation, and the sensor's own
std in its episodes (the convention a sensor-trained policy is deployed on the estimate with); ``--handover-lr 0.1``
multiplies the learning rate by 0.1 once --teacher-until of the steps are done.
``--no-wrench-std`` holds the observation's wrench_std at 0 in training and in every evaluation of the run: the
policy acts on the wrench mean alone, as a sensor-trained policy does.
"""

from __future__ import annotations

import argparse
import json
import sys

from estimator.commands import cli_description, count_noun


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``train-policy`` sub-parser."""
    from policies.sb3 import ALGOS, DEFAULT_ENV_ID, OBS_MODES, STUDENT_STD_MODES
    from policies.teacher_curriculum import SCHEDULES

    parser = subparsers.add_parser(
        "train-policy",
        help="train a PPO/SAC agent (observation: proprioception, sensor, delayed sensor or FDN estimate)",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--algo", choices=ALGOS, default="ppo", help="algorithm (default: ppo)")
    parser.add_argument("--obs", choices=OBS_MODES, default="proprio",
                        help="observation: proprio (no wrench), sensor, delayed (sensor + 100 ms) or fdn estimate")
    parser.add_argument("--steps", type=int, default=None, help="env steps (default: the YAML's n_timesteps)")
    parser.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    parser.add_argument("--out", required=True, help="run directory")
    parser.add_argument("--env", default=DEFAULT_ENV_ID, help=f"env id (default: {DEFAULT_ENV_ID})")
    parser.add_argument("--env-kwargs", default="{}",
                        help='env constructor overrides as JSON, e.g. \'{"episode_seconds": 5}\'')
    parser.add_argument("--source-kwargs", default="{}",
                        help='wrench-source keywords as JSON, e.g. \'{"forecaster": "CHECKPOINT_DIR"}\' for --obs fdn')
    parser.add_argument("--conf-file", default=None,
                        help="RL-Zoo-style hyperparameter YAML (default: the shipped one)")
    parser.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the YAML's n_envs)")
    parser.add_argument("--vec-env", choices=("subproc", "dummy"), default="subproc",
                        help="VecEnv class (default: subproc)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="env steps between evaluations (default: 20000)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per periodic evaluation (default: 5)")
    parser.add_argument("--episodes", type=int, default=10,
                        help="final seeded evaluation episodes (default: 10; 0: none)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--teacher", default=None, choices=[m for m in OBS_MODES if m != "proprio"],
                        help="privileged source served early in training instead of --obs's (e.g. sensor)")
    parser.add_argument("--teacher-until", type=float, default=0.5,
                        help="fraction of the steps at which the teacher's share reaches 0 (default: 0.5)")
    parser.add_argument("--teacher-schedule", choices=SCHEDULES, default="linear",
                        help="linear: the teacher's share falls from 1 to 0 at --teacher-until; step: 1 until then, "
                             "0 after (default: linear)")
    parser.add_argument("--student-std", choices=STUDENT_STD_MODES, default="own",
                        help="with --teacher: the std served in the estimate's episodes: own (its std) or zero (the "
                             "sensor's convention; 0 in evaluation too) (default: own)")
    parser.add_argument("--handover-lr", type=float, default=1.0,
                        help="with --teacher: factor on the learning rate after the hand-over (default: 1)")
    parser.add_argument("--no-wrench-std", action="store_true",
                        help="hold wrench_std at 0: the policy sees the wrench mean only")
    parser.set_defaults(command="train-policy")
    return parser


def run(args: argparse.Namespace) -> int:
    """Train (and evaluate) as described by ``args``; returns 0 on success, 2 on a usage error."""
    parsed = {}
    for flag, text in (("--env-kwargs", args.env_kwargs), ("--source-kwargs", args.source_kwargs)):
        try:
            parsed[flag] = json.loads(text)
            if not isinstance(parsed[flag], dict):
                raise ValueError("must be a JSON object")
        except (json.JSONDecodeError, ValueError) as exc:
            print(f"fdn train-policy: bad {flag} {text!r}: {exc}", file=sys.stderr)
            return 2
    from policies.force_eval import summarise
    from policies.sb3 import evaluate_run, train_policy

    try:
        config = train_policy(args.algo, args.obs, args.steps, args.seed, args.out, env_id=args.env,
                              env_kwargs=parsed["--env-kwargs"], hyperparams_file=args.conf_file,
                              n_envs=args.n_envs, vec_env=args.vec_env, eval_freq=args.eval_freq,
                              n_eval_episodes=args.eval_episodes, progress_bar=not args.no_progress,
                              source_kwargs=parsed["--source-kwargs"], teacher=args.teacher,
                              teacher_until=args.teacher_until, teacher_schedule=args.teacher_schedule,
                              wrench_std=not args.no_wrench_std, student_std=args.student_std,
                              handover_lr=args.handover_lr)
    except (KeyError, ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"fdn train-policy: {exc}", file=sys.stderr)
        return 2
    print(f"trained {config.algo} ({config.obs}) on {config.env_id}: {config.steps} steps in {config.wall_s:.1f} s "
          f"({config.steps_per_s:.0f} env steps/s, {config.n_envs} envs) -> {args.out}")
    if args.episodes > 0:
        rows = evaluate_run(args.out, episodes=args.episodes)
        stats = summarise(rows)
        print(f"evaluation over {count_noun(args.episodes, 'episode')}: return {stats['return_mean']:.1f} ± "
              f"{stats['return_std']:.1f}, RMS normal-force error {stats['rms_force_error_N_mean']:.1f} N "
              f"(table: {args.out}/eval.md)")
    return 0
