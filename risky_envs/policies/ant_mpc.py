"""Predictive-sampling MPC for RiskyAnt (risky and risk-averse variants), planned with ``mujoco.rollout``.

Each env step: ``N_CANDIDATES`` open-loop plans (the previous best plan, shifted by one step, plus Gaussian
noise on ``N_KNOTS`` knots linearly interpolated over ``HORIZON`` env steps; candidate 0 is the noise-free
plan) are rolled out from the env's full physics state in one multi-threaded ``mujoco.rollout`` call. The
cheapest is kept and its first action executed (MuJoCo MPC's simplest planner, "predictive sampling").

Cost of a plan = mean over the horizon of (distance to goal + posture penalties) + ``FINAL_WEIGHT`` × final
distance. The risky variant uses the straight-line distance, so it walks through the risky circle. The
risk-averse one uses the shortest-path distance around the circle inflated by ``AVERSE_MARGIN`` and pays a
large penalty per step within ``KEEP_OUT_MARGIN`` of the circle (a distance alone lets it stall at the edge).
Posture penalties keep the Ant walking: tipping over (torso up-axis z below ``MIN_UPRIGHT``), sinking
(torso below ``MIN_HEIGHT``) and hopping (torso above ``MAX_HEIGHT``; without it the Ant hops a third of the
time). The rollouts are noise-free: the planner does not model the region's transition noise.

Reads privileged state from the env's MuJoCo data, so it needs the unwrapped
:class:`~risky_envs.envs.ant.RiskyAntEnv`. All sampling comes from ``seed``.
"""

from __future__ import annotations

import numpy as np

N_CANDIDATES = 32
HORIZON = 15  # env steps
N_KNOTS = 4
NOISE_STD = 0.5  # of the knot perturbations (actions are in [-1, 1])
FINAL_WEIGHT = 5.0
MIN_UPRIGHT, MIN_HEIGHT, MAX_HEIGHT = 0.6, 0.35, 0.95
POSTURE_PENALTY = 20.0  # per horizon step with a bad posture
AVERSE_MARGIN = 0.6  # inflation of the circle for the shortest-path distance (m)
KEEP_OUT_MARGIN = 0.2  # the keep-out disc is the circle inflated by this much (m)
KEEP_OUT_PENALTY = 100.0  # per horizon step inside the keep-out disc
N_THREADS = 2


def detour_distance(points: np.ndarray, goal: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """Shortest planar path length from each of ``points`` (..., 2) to ``goal`` that stays out of the disc.

    Points inside the disc are treated as on its edge. Where the straight segment misses the disc, this is
    the Euclidean distance; otherwise the two tangent segments plus the arc between the tangent points.
    """
    p, g = points - center, goal - center
    dp = np.maximum(np.linalg.norm(p, axis=-1), radius)
    dg = max(float(np.linalg.norm(g)), radius)
    straight = np.linalg.norm(points - goal, axis=-1)
    cos_angle = (p @ g) / (np.maximum(np.linalg.norm(p, axis=-1), 1e-12) * max(np.linalg.norm(g), 1e-12))
    angle = np.arccos(np.clip(cos_angle, -1.0, 1.0))  # angle at the centre between point and goal
    arc = angle - np.arccos(radius / dp) - np.arccos(radius / dg)
    detour = np.sqrt(dp**2 - radius**2) + np.sqrt(dg**2 - radius**2) + radius * arc
    return np.where(arc > 0.0, detour, straight)


class AntMPCPolicy:
    """Behaviour policy for ``RiskyAnt-v0``; ``predict`` follows SB3's signature."""

    def __init__(self, env, risky: bool, seed: int | None = None):
        import mujoco  # the policies package is imported without mujoco
        from mujoco import rollout

        self._mujoco = mujoco
        self._env = env
        self.risky = bool(risky)
        self._goal = np.asarray(env.goal, dtype=float)
        self._center = np.asarray(env.risky_center, dtype=float)
        self._radius = float(env.risky_radius)
        self._rng = np.random.default_rng(seed)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._state = np.empty(mujoco.mj_stateSize(env.model, self._spec))
        self._datas = [mujoco.MjData(env.model) for _ in range(N_THREADS)]
        self._pool = rollout.Rollout(nthread=N_THREADS)
        self._knot_times = np.linspace(0.0, HORIZON - 1, N_KNOTS)
        self._frame_skip = env.frame_skip
        self.reset()

    def reset(self) -> None:
        """Start a new episode from a zero plan."""
        self._plan = np.zeros((HORIZON, self._env.model.nu))  # (H, nu) best dense plan

    def _candidates(self) -> np.ndarray:
        """(N, H, nu) dense plans: shifted previous best plus knot noise (candidate 0 without noise)."""
        steps = np.arange(HORIZON)
        shifted = np.vstack([self._plan[1:], self._plan[-1:]])
        knots = np.stack([np.interp(self._knot_times, steps, shifted[:, j]) for j in range(shifted.shape[1])], -1)
        noise = self._rng.normal(0.0, NOISE_STD, size=(N_CANDIDATES, *knots.shape))
        noise[0] = 0.0
        knots = np.clip(knots + noise, -1.0, 1.0)  # (N, K, nu)
        # linear interpolation of the knots at every env step: weights (H, K)
        weights = np.clip(1.0 - np.abs(steps[:, None] - self._knot_times[None, :]) / self._knot_times[1], 0.0, 1.0)
        return np.einsum("hk,nku->nhu", weights, knots)

    def _costs(self, states: np.ndarray) -> np.ndarray:
        """Cost of each plan from its (N, H, nstate) states at the env-step ends."""
        qpos = states[..., 1:]  # full-physics state = [time, qpos, qvel, ...]
        xy, z, quat = qpos[..., 0:2], qpos[..., 2], qpos[..., 3:7]
        upright = 1.0 - 2.0 * (quat[..., 1] ** 2 + quat[..., 2] ** 2)  # z of the torso's up axis
        bad_posture = (upright < MIN_UPRIGHT) | (z < MIN_HEIGHT) | (z > MAX_HEIGHT)
        if self.risky:
            distance = np.linalg.norm(xy - self._goal, axis=-1)
            penalty = POSTURE_PENALTY * bad_posture
        else:
            distance = detour_distance(xy, self._goal, self._center, self._radius + AVERSE_MARGIN)
            near = np.linalg.norm(xy - self._center, axis=-1) < self._radius + KEEP_OUT_MARGIN
            penalty = POSTURE_PENALTY * bad_posture + KEEP_OUT_PENALTY * near
        return (distance + penalty).mean(axis=1) + FINAL_WEIGHT * distance[:, -1]

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        """Plan from the env's current physics state; return ``(action, None)`` (the observation is not needed).

        ``deterministic`` is accepted for SB3 compatibility: the plan sampling is always on, seeded by ``seed``.
        """
        mj, model, data = self._mujoco, self._env.model, self._env.data
        mj.mj_getState(model, data, self._state, self._spec)
        plans = self._candidates()
        control = np.repeat(plans, self._frame_skip, axis=1)  # (N, H * frame_skip, nu)
        states, _ = self._pool.rollout(
            model, self._datas, self._state[None], control, initial_warmstart=data.qacc_warmstart[None]
        )
        env_step_ends = states[:, self._frame_skip - 1 :: self._frame_skip]  # (N, H, nstate)
        best = int(np.argmin(self._costs(env_step_ends)))
        self._plan = plans[best]
        return self._plan[0].astype(np.float32), None

    def close(self) -> None:
        """Stop the rollout threads."""
        self._pool.close()
