"""The mechanism engine (rpr_mechanism) against independent references.

- The 2-RPR through the engine against the hand-derived model (rpr_plant.model, rpr_control.law,
  the thesis' closed forms) at 1000 random states.  The URDF's joints are (theta1, zeta1,
  theta3 - theta1, theta2, zeta2), the hand model's (theta1, zeta1, theta2, zeta2, theta3): the
  linear map q_urdf = T q_hand gives M_urdf = T^-T M T^-1, B_urdf = T^-T B, Gamma_urdf =
  Gamma T^-1.  Tolerance 1e-10 (relative for efforts): both sides are a few hundred floating-point
  operations on O(1) values, the solves well conditioned away from the singular states excluded
  below; measured agreement is about 1e-13.
- Every shipped mechanism's constrained forward dynamics against Pinocchio's (its URDF through
  buildModelFromUrdf, one RigidConstraintModel per closure) at 200 random consistent states,
  1e-9 relative to the largest acceleration (measured about 1e-13).
- Every bad description of issue 21 item 9: one sentence, DescriptionError.
- The kernel cache: a second load derives nothing; a changed description or a corrupt file is
  derived again.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from support import random_consistent_states

import rpr_mechanism.mechanism as engine
from rpr_control import law as hand_law
from rpr_mechanism import DescriptionError, load_mechanism
from rpr_plant import model as hand
from rpr_plant.dynamics import forward_dynamics as hand_forward_dynamics
from rpr_plant.model import HAND_FROM_URDF, URDF_FROM_HAND

MECHANISMS = Path(__file__).resolve().parents[1] / "config" / "mechanisms"
SHIPPED = ("2rpr", "fivebar", "3rpr")


@pytest.fixture(autouse=True)
def private_cache(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test module run derives into a cache of its own (shared by its tests)."""
    monkeypatch.setenv("RPR_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "mechanism-cache"))


@pytest.fixture(scope="module")
def rpr2(tmp_path_factory: pytest.TempPathFactory) -> engine.Mechanism:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RPR_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "mechanism-cache"))
        return load_mechanism(MECHANISMS / "2rpr")


def random_hand_states(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Consistent states of the hand model from random platform poses and rates.

    Leg lengths > 0.3 m and at least 2 degrees from the drive singularity (A well conditioned).
    """
    rng = np.random.default_rng(seed)
    p = hand.ManipulatorParams()
    poses = np.column_stack(
        [
            rng.uniform(0.3, 1.0, 4 * count),
            rng.uniform(0.5, 1.2, 4 * count),
            rng.uniform(4.5, 6.2, 4 * count),
        ]
    )
    q, qd = hand.inverse_kinematics(p, poses, rng.normal(size=poses.shape))
    keep = (
        np.all(np.isfinite(q), axis=-1)
        & (q[:, 1] > 0.3)
        & (q[:, 3] > 0.3)
        & (hand.singularity_distance(q) > np.radians(2.0))
    )
    return q[keep][:count], qd[keep][:count]


def test_the_2rpr_engine_equals_the_hand_derived_model(rpr2: engine.Mechanism) -> None:
    p = hand.ManipulatorParams()
    q, qd = random_hand_states(1000, seed=7)
    assert len(q) == 1000
    rng = np.random.default_rng(8)
    qdd = rng.normal(size=q.shape)
    t, ti = URDF_FROM_HAND, HAND_FROM_URDF
    qu, qdu, qddu = q @ t.T, qd @ t.T, qdd @ t.T
    tol = 1e-10

    def close(ours: np.ndarray, theirs: np.ndarray) -> None:
        np.testing.assert_allclose(
            ours, theirs, rtol=0, atol=tol * max(1.0, np.max(np.abs(theirs)))
        )

    assert rpr2.joint_names == ("theta1", "zeta1", "theta3_minus_theta1", "theta2", "zeta2")
    close(engine.loop_closure(rpr2, qu), hand.loop_closure(p, q))
    close(engine.task_pose(rpr2, qu), hand.platform_pose(p, q))
    close(engine.gamma(rpr2, qu), hand.gamma(p, q) @ ti)
    close(engine.gamma_dot(rpr2, qu, qdu), hand.gamma_dot(p, q, qd) @ ti)
    close(
        engine.gamma_ddot_qd(rpr2, qu, qdu, qddu),
        np.einsum("nij,nj->ni", hand.gamma_ddot(p, q, qd, qdd), qd),
    )
    close(engine.mass_matrix(rpr2, qu), ti.T @ hand.mass_matrix(p, q) @ ti)
    close(engine.mass_matrix_dot(rpr2, qu, qdu), ti.T @ hand.mass_matrix_dot(p, q, qd) @ ti)
    close(engine.bias(rpr2, qu, qdu), hand.bias_vector(p, q, qd) @ ti)
    close(engine.bias_dot(rpr2, qu, qdu, qddu), hand.bias_vector_dot(p, q, qd, qdd) @ ti)
    close(engine.total_energy(rpr2, qu, qdu), hand.total_energy(p, q, qd))
    efforts = rng.normal(scale=50.0, size=(len(q), 3))
    qdd_hand, lam_hand = hand_forward_dynamics(p, q, qd, efforts)
    qdd_ours, lam_ours = engine.forward_dynamics(rpr2, qu, qdu, efforts)
    close(qdd_ours, qdd_hand @ t.T)
    close(lam_ours, lam_hand)
    # Eq. (2.9): the combination c = e_theta2 + k e_(theta3) of Eq. (4.105) and its rate.
    c, c_dot, s = engine.singular_combination(rpr2, qu, qdu)
    k, k_dot = hand.singular_row_coefficient(p, q, qd)
    assert np.all(s == rpr2.joint_index("theta2"))
    close(c[:, 3], np.ones(len(q)))
    close(c[:, 2], k)
    close(c_dot[:, 2], k_dot)
    close(engine.singularity_distance(rpr2, qu), hand.singularity_distance(q))
    # Both laws: the efforts of the command acceleration u and jerk u-dot.
    u, u_dot = rng.normal(size=(len(q), 3)), rng.normal(size=(len(q), 3))
    qdd_u = engine.joint_accelerations(rpr2, qu, qdu, u)
    close(qdd_u, hand.joint_accelerations(p, q, qd, u) @ t.T)
    _, regular = engine.inverse_dynamics(rpr2, qu, qdu, qdd_u)
    close(regular, hand_law.regular_law_efforts(p, q, qd, u))
    qddd_u = engine.joint_jerks(rpr2, qu, qdu, qdd_u, u_dot)
    _, modified = engine.modified_inverse_dynamics(rpr2, qu, qdu, qdd_u, qddd_u)
    close(modified, hand_law.modified_law_efforts(p, q, qd, u, u_dot))
    close(engine.regular_law_efforts(rpr2, qu, qdu, u), regular)
    close(engine.modified_law_efforts(rpr2, qu, qdu, u, u_dot), modified)
    close(engine.task_velocity(rpr2, qu, qdu), hand.platform_velocity(p, q, qd))
    # The consistency residual of Eq. (4.107).
    close(
        engine.consistency_residual(rpr2, qu, qdu, qddu),
        hand.consistency_residual(p, q, qd, qdd),
    )


def test_a_model_error_scales_the_bodies_as_the_hand_derived_model_does(
    rpr2: engine.Mechanism,
) -> None:
    """mass_scale 0.95 (Table 1's model error) and a stack of two models, against the hand M."""
    q, qd = random_hand_states(4, seed=21)
    qu, qdu = q @ URDF_FROM_HAND.T, qd @ URDF_FROM_HAND.T
    ti = HAND_FROM_URDF
    scaled = hand.ManipulatorParams().scaled(0.95)
    expected = ti.T @ hand.mass_matrix(scaled, q) @ ti
    np.testing.assert_allclose(engine.mass_matrix(rpr2.scaled(0.95), qu), expected, atol=1e-12)
    both = engine.Mechanism.stack([rpr2, rpr2.scaled(0.95)])
    np.testing.assert_allclose(
        engine.bias(both, qu[:2], qdu[:2])[1],
        hand.bias_vector(scaled, q[1], qd[1]) @ ti,
        atol=1e-12,
    )
    offset = rpr2.with_factors({"centre": 1.1}, bodies=("platform",))
    assert np.count_nonzero(offset.parameters != rpr2.parameters) == 1  # the platform's centre u


def test_one_state_and_a_batch_are_the_same_code(rpr2: engine.Mechanism) -> None:
    q, qd = random_hand_states(5, seed=3)
    qu, qdu = q @ URDF_FROM_HAND.T, qd @ URDF_FROM_HAND.T
    efforts = np.array([10.0, -20.0, 30.0])
    batch_qdd, _ = engine.forward_dynamics(rpr2, qu, qdu, efforts)
    for i in range(len(q)):
        one_qdd, _ = engine.forward_dynamics(rpr2, qu[i], qdu[i], efforts)
        assert one_qdd.shape == (5,)
        np.testing.assert_allclose(one_qdd, batch_qdd[i], rtol=1e-13, atol=1e-12)


class PinocchioDynamics:
    """Pinocchio's constrained forward dynamics of a description, in the engine's joint order.

    The URDF through buildModelFromUrdf, one RigidConstraintModel per closure (CONTACT_3D for
    '3d', CONTACT_6D for '6d', LOCAL), constraintDynamics with the proximal solver.
    """

    def __init__(self, mechanism: engine.Mechanism) -> None:
        pin = pytest.importorskip("pinocchio")
        self.pin = pin
        directory = mechanism.description.directory
        self.model = pin.buildModelFromUrdf(str(directory / "robot.urdf"))
        self.model.gravity.linear = mechanism.description.gravity
        self.data = self.model.createData()
        self.constraints = pin.StdVec_RigidConstraintModel()
        for (a, b), kind in zip(
            mechanism.description.closed_loop, mechanism.description.closure_types, strict=True
        ):
            frame_a = self.model.frames[self.model.getFrameId(a)]
            frame_b = self.model.frames[self.model.getFrameId(b)]
            contact = pin.ContactType.CONTACT_3D if kind == "3d" else pin.ContactType.CONTACT_6D
            self.constraints.append(
                pin.RigidConstraintModel(
                    contact,
                    self.model,
                    frame_a.parentJoint,
                    frame_a.placement,
                    frame_b.parentJoint,
                    frame_b.placement,
                    pin.ReferenceFrame.LOCAL,
                )
            )
        self.constraint_data = pin.StdVec_RigidConstraintData()
        for constraint in self.constraints:
            self.constraint_data.append(constraint.createData())
        pin.initConstraintDynamics(self.model, self.data, self.constraints, self.constraint_data)
        self.settings = pin.ProximalSettings(1e-14, 1e-12, 100)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.order = [mechanism.joint_index(j) for j in names]
        self.continuous = [joint.nq == 2 for joint in self.model.joints[1:]]
        self.actuated = [names.index(mechanism.joint_names[j]) for j in mechanism.actuated]

    def accelerations(self, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Qdd (m,) in the engine's order for one state and the actuators' efforts."""
        values = []
        for index, two in zip(self.order, self.continuous, strict=True):
            values += [np.cos(q[index]), np.sin(q[index])] if two else [q[index]]
        tau = np.zeros(len(self.order))
        tau[self.actuated] = efforts
        theirs = self.pin.constraintDynamics(
            self.model,
            self.data,
            np.array(values),
            qd[self.order],
            tau,
            self.constraints,
            self.constraint_data,
            self.settings,
        )
        qdd = np.zeros(len(self.order))
        qdd[self.order] = theirs
        return qdd


@pytest.mark.parametrize("name", SHIPPED)
def test_forward_dynamics_equal_pinocchios(name: str) -> None:
    mechanism = load_mechanism(MECHANISMS / name)
    pinocchio = PinocchioDynamics(mechanism)
    rng = np.random.default_rng(11)
    q, qd = random_consistent_states(mechanism, 200, seed=12)
    efforts = rng.normal(scale=5.0, size=(len(q), len(mechanism.actuated)))
    ours, _ = engine.forward_dynamics(mechanism, q, qd, efforts)
    for i in range(len(q)):
        theirs = pinocchio.accelerations(q[i], qd[i], efforts[i])
        scale = max(1.0, float(np.max(np.abs(theirs))))
        np.testing.assert_allclose(ours[i], theirs, rtol=0, atol=1e-9 * scale)


def test_one_pinocchio_rk4_step_from_every_state_of_a_crossing_run_lands_on_the_next(
    rpr2: engine.Mechanism,
) -> None:
    """Issue 21 item 7: the plant's steps of arc-two-crossings replayed one by one by Pinocchio.

    The run: zoh, two crossings.  One classical RK4 step of dt from every recorded state, on
    Pinocchio's forward dynamics, lands within 1e-9 (m, rad, m/s, rad/s) of the next recorded
    state (measured 8e-11: the plant projects onto the loop closure after each step,
    Pinocchio's step does not).  An open-loop replay from the first state would not be fair:
    it drifts e-fold every ~0.05 s after the second crossing.
    """
    from rpr_analysis.offline import simulate
    from rpr_analysis.scenarios import load_manipulator, load_scenario

    scenario = load_scenario("arc-two-crossings")
    series = simulate(scenario, load_manipulator(), "zoh")
    assert (
        np.count_nonzero(
            np.diff(np.sign(hand.drive_determinant(hand.ManipulatorParams(), series.q)))
        )
        == 2
    )
    pinocchio = PinocchioDynamics(rpr2)
    q, qd = series.q @ URDF_FROM_HAND.T, series.qd @ URDF_FROM_HAND.T
    dt = scenario.dt
    worst = 0.0
    for k in range(len(q) - 1):

        def rate(y: np.ndarray, efforts: np.ndarray = series.efforts[k]) -> np.ndarray:
            return np.concatenate((y[5:], pinocchio.accelerations(y[:5], y[5:], efforts)))

        y = np.concatenate((q[k], qd[k]))
        k1 = rate(y)
        k2 = rate(y + 0.5 * dt * k1)
        k3 = rate(y + 0.5 * dt * k2)
        k4 = rate(y + dt * k3)
        stepped = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        worst = max(worst, float(np.max(np.abs(stepped - np.concatenate((q[k + 1], qd[k + 1]))))))
    assert worst < 1e-9


def test_a_second_load_derives_nothing_and_a_changed_description_derives_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture
) -> None:
    monkeypatch.setenv("RPR_CACHE_DIR", str(tmp_path / "cache"))
    directory = tmp_path / "fivebar"
    shutil.copytree(MECHANISMS / "fivebar", directory)
    load_mechanism(directory)
    assert "deriving the equations" in capfd.readouterr().err
    first = load_mechanism(directory)
    assert capfd.readouterr().err == ""
    urdf = directory / "robot.urdf"
    urdf.write_text(urdf.read_text().replace('<mass value="0.1"/>', '<mass value="0.2"/>', 1))
    changed = load_mechanism(directory)
    assert "deriving the equations" in capfd.readouterr().err
    assert not np.array_equal(first.parameters, changed.parameters)
    (cached,) = [
        p
        for p in (tmp_path / "cache").iterdir()
        if p.read_text().find(changed.description.digest) > 0
    ]
    cached.write_text(cached.read_text()[:200] + "\nthis is not python\n")
    again = load_mechanism(directory)
    assert "deriving the equations" in capfd.readouterr().err
    np.testing.assert_array_equal(
        engine.mass_matrix(again, again.home), engine.mass_matrix(changed, changed.home)
    )


def test_a_plane_that_is_not_the_roots_x_y_gives_the_same_dynamics(tmp_path: Path) -> None:
    """The five-bar hung from a root link by a fixed joint turned out of x-y (a CAD export)."""
    directory = tmp_path / "tilted"
    directory.mkdir()
    rpy = np.array([1.1, -0.4, 0.7])
    text = (MECHANISMS / "fivebar" / "robot.urdf").read_text()
    text = text.replace(
        '  <link name="base_link"/>\n',
        '  <link name="world"/>\n  <joint name="mount" type="fixed">\n    <parent link="world"/>\n'
        '    <child link="base_link"/>\n'
        f'    <origin xyz="0.3 -0.2 0.5" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>\n'
        '  </joint>\n  <link name="base_link"/>\n',
    )
    (directory / "robot.urdf").write_text(text)
    from rpr_mechanism.description import rotation_rpy

    gravity = rotation_rpy(rpy) @ np.array([0.3, -2.0, -9.81])
    yaml_text = (MECHANISMS / "fivebar" / "robot.yaml").read_text()
    yaml_text = yaml_text.replace("gravity: [0.0, 0.0, -9.81]", f"gravity: {gravity.tolist()}")
    yaml_text = yaml_text.replace("task: [x, y]", "task: [x, z]")
    (directory / "robot.yaml").write_text(yaml_text)
    reference_dir = tmp_path / "flat"
    shutil.copytree(MECHANISMS / "fivebar", reference_dir)
    flat_yaml = reference_dir / "robot.yaml"
    flat_yaml.write_text(
        flat_yaml.read_text().replace("gravity: [0.0, 0.0, -9.81]", "gravity: [0.3, -2.0, -9.81]")
    )
    tilted, flat = load_mechanism(directory), load_mechanism(reference_dir)
    np.testing.assert_allclose(tilted.home, flat.home, atol=1e-12)
    q, qd = random_consistent_states(flat, 20, seed=5)
    np.testing.assert_allclose(
        engine.mass_matrix(tilted, q), engine.mass_matrix(flat, q), atol=1e-12
    )
    efforts = np.array([0.01, -0.02])
    np.testing.assert_allclose(
        engine.forward_dynamics(tilted, q, qd, efforts)[0],
        engine.forward_dynamics(flat, q, qd, efforts)[0],
        rtol=1e-10,
        atol=1e-9,
    )
    points = engine.frame_positions(flat, q)[:, list(flat.description.links).index("tip1")]
    world = np.array([0.3, -0.2, 0.5]) + points @ rotation_rpy(rpy).T
    np.testing.assert_allclose(engine.task_pose(tilted, q), world[:, [0, 2]], atol=1e-12)


def write(directory: Path, urdf: str | None = None, yaml_text: str | None = None) -> Path:
    shutil.copytree(MECHANISMS / "fivebar", directory)
    if urdf is not None:
        (directory / "robot.urdf").write_text(urdf)
    if yaml_text is not None:
        (directory / "robot.yaml").write_text(yaml_text)
    return directory


FIVEBAR_URDF = (MECHANISMS / "fivebar" / "robot.urdf").read_text()
FIVEBAR_YAML = (MECHANISMS / "fivebar" / "robot.yaml").read_text()


def type_one_home() -> str:
    """The five-bar's robot.yaml with a closed home where leg 1 is stretched (qp1 = 0)."""
    d, length = 0.118, 0.09
    qa1 = np.pi / 3
    tip = np.array([-d / 2, 0.0]) + 2 * length * np.array([np.cos(qa1), np.sin(qa1)])
    to_tip = tip - np.array([d / 2, 0.0])
    r = np.linalg.norm(to_tip)
    qa2 = np.arctan2(to_tip[1], to_tip[0]) - np.arccos(r / (2 * length))
    elbow = np.array([d / 2, 0.0]) + length * np.array([np.cos(qa2), np.sin(qa2)])
    qp2 = np.arctan2(*(tip - elbow)[::-1]) - qa2
    home = f"home: {{qa1: {float(qa1)!r}, qp1: 0.0, qa2: {float(qa2)!r}, qp2: {float(qp2)!r}}}"
    lines = [home if line.startswith("home:") else line for line in FIVEBAR_YAML.splitlines()]
    return "\n".join(lines) + "\n"


TYPE_ONE_HOME = type_one_home()
BAD_DESCRIPTIONS = {
    "missing yaml": (None, None, "robot.yaml: does not exist"),
    "missing key": (
        None,
        FIVEBAR_YAML.replace("effector: tip1\n", ""),
        "the key 'effector' is missing",
    ),
    "unknown key": (
        None,
        FIVEBAR_YAML + "efector: tip1\n",
        "unknown key 'efector' (did you mean 'effector'?)",
    ),
    "unknown frame": (
        None,
        FIVEBAR_YAML.replace("[[tip1, tip2]]", "[[tip1, tip3]]"),
        "'tip3' is not a frame",
    ),
    "unknown joint": (
        None,
        FIVEBAR_YAML.replace("[qa1, qa2]", "[qa1, qb2]"),
        "'qb2' is not a joint",
    ),
    "same branch": (
        None,
        FIVEBAR_YAML.replace("[[tip1, tip2]]", "[[distal1, tip1]]"),
        "on the same branch",
    ),
    "non-planar joint": (
        FIVEBAR_URDF.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 1 0"/>', 2).replace(
            '<axis xyz="0 1 0"/>', '<axis xyz="0 0 1"/>', 1
        ),
        None,
        "only planar mechanisms are supported",
    ),
    "floating joint": (
        FIVEBAR_URDF.replace('type="continuous"', 'type="floating"', 1),
        None,
        "of type 'floating'",
    ),
    "A not square": (
        None,
        FIVEBAR_YAML.replace("[qa1, qa2]", "[qa1]"),
        "A of Eq. (2.8) must be square",
    ),
    "too many closure rows": (
        None,
        FIVEBAR_YAML.replace("[[tip1, tip2]]", "[[tip1, tip2], [tip2, tip1]]").replace(
            "['3d']", "['3d', '3d']"
        ),
        "Gamma (Eq. 2.5) must be square",
    ),
    "home does not close": (
        FIVEBAR_URDF.replace('xyz="0.059 0 0"', 'xyz="1.059 0 0"'),
        None,
        "the loop does not close near home (|phi| = ",
    ),
    "Type I home": (None, TYPE_ONE_HOME, "inverse-kinematic (Type I) singularity"),
}


@pytest.mark.parametrize("case", BAD_DESCRIPTIONS)
def test_bad_descriptions_are_one_sentence(case: str, tmp_path: Path) -> None:
    urdf, yaml_text, message = BAD_DESCRIPTIONS[case]
    directory = write(tmp_path / "m", urdf, yaml_text)
    if case == "missing yaml":
        (directory / "robot.yaml").unlink()
    with pytest.raises(DescriptionError) as error:
        load_mechanism(directory)
    text = str(error.value)
    assert message in text
    assert "\n" not in text
    assert str(directory) in text


def test_poses_and_projections_equal_the_hand_derived_ones(rpr2: engine.Mechanism) -> None:
    """solve_pose and project_onto_closure against the hand model's closed forms.

    The hand model's projection keeps theta1, zeta1, theta3: the effector's branch.
    """
    from rpr_mechanism.kinematics import project_onto_closure, solve_pose

    p = hand.ManipulatorParams()
    q, qd = random_hand_states(200, seed=31)
    x, xd = hand.platform_pose(p, q), hand.platform_velocity(p, q, qd)
    rng = np.random.default_rng(32)
    near = q @ URDF_FROM_HAND.T + rng.normal(scale=0.02, size=q.shape)
    q_ours, qd_ours = solve_pose(rpr2, x, near, xd)
    np.testing.assert_allclose(q_ours, q @ URDF_FROM_HAND.T, atol=1e-10)
    np.testing.assert_allclose(qd_ours, qd @ URDF_FROM_HAND.T, atol=1e-9)
    bumped, bumped_rate = q + rng.normal(scale=1e-4, size=q.shape), qd + rng.normal(size=q.shape)
    q_hand, qd_hand = hand.project_onto_loop_closure(p, bumped, bumped_rate)
    q_proj, qd_proj = project_onto_closure(
        rpr2, bumped @ URDF_FROM_HAND.T, bumped_rate @ URDF_FROM_HAND.T
    )
    np.testing.assert_allclose(q_proj, q_hand @ URDF_FROM_HAND.T, atol=1e-12)
    np.testing.assert_allclose(qd_proj, qd_hand @ URDF_FROM_HAND.T, atol=1e-10)
    one_q, one_qd = project_onto_closure(
        rpr2, bumped[0] @ URDF_FROM_HAND.T, bumped_rate[0] @ URDF_FROM_HAND.T
    )
    np.testing.assert_allclose(one_q, q_proj[0], atol=1e-14)


def test_a_path_is_solved_by_continuation_and_its_crossing_found_by_the_signed_measure(
    rpr2: engine.Mechanism,
) -> None:
    """The thesis' line (Section 4.6), solved along and crossed.

    Its configurations against the closed-form inverse kinematics; the sign change of the
    signed measure at the crossing the planner finds with the hand model (s_d =
    0.6618041289032811 m); the measure's slope against a central difference (step 1e-6 m:
    truncation 1e-12, round-off 1e-10, so rel=1e-8).
    """
    from rpr_control.paths import LinePath, find_crossings
    from rpr_mechanism.kinematics import solve_along

    p = hand.ManipulatorParams()
    line = LinePath(0.8, 0.916, np.radians(200.0), 1.5, np.radians(320.0))
    s = np.linspace(0.0, 1.5, 1501)
    poses = line.pose(s)
    q_hand, _ = hand.inverse_kinematics(p, poses)
    start = q_hand[0] @ URDF_FROM_HAND.T
    q, _ = solve_along(rpr2, poses, start)
    np.testing.assert_allclose(q, q_hand @ URDF_FROM_HAND.T, atol=1e-10)
    tangent = line.derivatives(s)[:, 1]
    _, dq = solve_along(rpr2, poses, start, tangent)
    measure, slope = engine.signed_singularity_measure(rpr2, q, dq)
    np.testing.assert_allclose(measure, np.sin(q_hand[:, 4] - q_hand[:, 2]), atol=1e-12)
    (change,) = np.flatnonzero(measure[:-1] * measure[1:] < 0.0)
    (s_d,) = find_crossings(p, line).s
    assert s[change] < s_d < s[change + 1]
    h = 1e-6
    ends = np.array([line.pose(s_d - h), line.pose(s_d + h)])
    (q_minus, q_plus), _ = solve_along(rpr2, ends, q[change])
    difference = np.diff(
        engine.signed_singularity_measure(rpr2, np.array([q_minus, q_plus]), np.zeros((2, 5)))[0]
    )[0] / (2 * h)
    (q_d,), (dq_d,) = solve_along(
        rpr2, np.array([line.pose(s_d)]), q[change], line.derivatives(np.array([s_d]))[:, 1]
    )
    assert engine.signed_singularity_measure(rpr2, q_d, dq_d)[1] == pytest.approx(
        difference, rel=1e-8
    )


def test_the_consistent_acceleration_equals_the_planners(rpr2: engine.Mechanism) -> None:
    """Eq. (4.107) solved for the path acceleration, against the planner's.

    At the thesis' crossing (10.7488 m/s^2 at v = 1.7 m/s: Section 4.6, thesis-notes.md item
    3) and at both crossings of arc-two-crossings (at two speeds each), against the planner's
    consistent_acceleration with the hand model: 1e-10 relative (measured about 1e-14).
    """
    from rpr_control.paths import ArcPath, LinePath, find_crossings
    from rpr_control.planner import consistent_acceleration

    p = hand.ManipulatorParams()
    line = LinePath(0.8, 0.916, np.radians(200.0), 1.5, np.radians(320.0))
    arc = ArcPath((0.60, 0.69), 0.30, np.radians(50.0), np.radians(300.0), np.radians(300.0))
    cases = [(line, 1.7)] + [(arc, v) for v in (2.4276, 2.0941)]
    for path, v in cases:
        for s in find_crossings(p, path).s:
            d = path.derivatives(s)
            q, _ = hand.inverse_kinematics(p, d[0])
            ours = engine.consistent_path_acceleration(rpr2, q @ URDF_FROM_HAND.T, d[1], d[2], v)
            theirs = consistent_acceleration(p, path, s, v)
            assert float(ours) == pytest.approx(theirs, rel=1e-10)
    (s_d,) = find_crossings(p, line).s
    d = line.derivatives(s_d)
    q, _ = hand.inverse_kinematics(p, d[0])
    thesis = engine.consistent_path_acceleration(rpr2, q @ URDF_FROM_HAND.T, d[1], d[2], 1.7)
    assert float(thesis) == pytest.approx(10.7488, abs=5e-5)


def test_the_shipped_mechanisms_cross_their_drive_singularity_where_their_geometry_says() -> None:
    """Each shipped mechanism crosses its drive singularity where its geometry says.

    The five-bar's vertical line through the middle crosses where the distal links align
    (y = sqrt(0.09^2 - (0.09 - 0.059)^2) = 0.08449 m, the elbows level with the tip); the
    3-RPR's platform turning on the spot from 30 to -30 degrees crosses at yaw 0 (similar
    triangles parallel: the leg lines meet in one point).  Grid 0.1 mm and 0.1 degree.
    """
    from rpr_mechanism.kinematics import solve_along

    fivebar = load_mechanism(MECHANISMS / "fivebar")
    y = np.linspace(0.13, 0.05, 801)
    q, _ = solve_along(fivebar, np.column_stack([np.zeros_like(y), y]), fivebar.home)
    measure, _ = engine.signed_singularity_measure(fivebar, q, np.zeros_like(q))
    (change,) = np.flatnonzero(measure[:-1] * measure[1:] < 0.0)
    expected = np.sqrt(0.09**2 - (0.09 - 0.059) ** 2)
    assert y[change + 1] < expected < y[change]
    assert np.degrees(engine.singularity_distance(fivebar, q[change])) < 0.1
    three = load_mechanism(MECHANISMS / "3rpr")
    yaw = np.radians(np.linspace(30.0, -30.0, 601))
    poses = np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), yaw])
    q, _ = solve_along(three, poses, three.home)
    measure, _ = engine.signed_singularity_measure(three, q, np.zeros_like(q))
    assert np.count_nonzero(measure[:-1] * measure[1:] < 0.0) + np.count_nonzero(measure == 0) == 1
    assert engine.singularity_distance(three, q[300]) < 1e-12  # yaw 0 exactly
    assert engine.singularity_distance(three, q[0]) > 0.2


def test_equally_dependent_rows_are_replaced_by_a_rule_not_by_rounding() -> None:
    """Equally dependent rows of Eq. (2.9) are chosen by a rule, not by rounding.

    The five-bar's two passive rows always tie (two unit rows: |v| = (1, 1)/sqrt 2); with no
    singular_row the first passive joint in q order (qp1) is replaced, at every state.
    """
    fivebar = load_mechanism(MECHANISMS / "fivebar")
    q, qd = random_consistent_states(fivebar, 50, seed=41)
    _, _, rows = engine.singular_combination(fivebar, q, qd)
    assert set(rows.tolist()) == {fivebar.joint_index("qp1")}
    one = [int(engine.singular_combination(fivebar, q[i], qd[i])[2]) for i in range(5)]
    assert one == [fivebar.joint_index("qp1")] * 5
