"""Assertions the test modules share."""


def one_line_error(capsys, *needles: str) -> str:
    """The captured stderr, asserted to be one line with every needle and no traceback."""
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err
