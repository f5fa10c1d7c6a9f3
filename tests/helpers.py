"""What the test modules share: assertions, the dm_env conformance case, a preexec_fn."""


def one_line_error(capsys, *needles: str) -> str:
    """The captured stderr, asserted to be one line with every needle and no traceback."""
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


def conformance_case(name: str, steps: int, actions: int):
    """dm_env's conformance ``TestCase`` (``dm_env.test_utils``) for task ``name``: episodes of
    ``steps`` control steps (seed 1), driven by ``actions`` uniform random actions."""
    import unittest

    import numpy as np
    from dm_env import test_utils

    from mjlos import tasks

    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return tasks.load(name, seed=1, max_steps=steps)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            spec = self.environment.action_spec()
            for _ in range(actions):
                yield rng.uniform(spec.minimum, spec.maximum)

    Case.__name__ = Case.__qualname__ = f"TestConformance_{name}"
    return Case


def project(model, data, camera: str, points, width: int, height: int):
    """Pixel (col, row) of world points through a model camera: pinhole looking along −z."""
    import numpy as np

    cam = model.camera(camera).id
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    f = 0.5 * height / np.tan(0.5 * np.radians(model.cam_fovy[cam]))
    local = (points - pos) @ rot  # camera frame: x right, y up, z backwards
    depth = -local[:, 2]
    assert np.all(depth > 0), "a point behind the camera"
    return np.column_stack(
        [0.5 * width + f * local[:, 0] / depth, 0.5 * height - f * local[:, 1] / depth]
    )


def default_sigint() -> None:
    """``preexec_fn`` for a child the test interrupts: SIGINT back to its default. A parent
    that ignores it (pytest started as a shell's background job, say) would pass that on, and
    the child would never see the Ctrl-C."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
