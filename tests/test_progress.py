"""The progress reporters: plain log lines, a quiet default, the text bar."""

import io

from gi_bench.progress import LogProgress, Progress, TqdmProgress, auto_progress, bar


class _Report:
    def summary_line(self) -> str:
        return "2 scenes done"


def test_log_lines_and_summary_go_to_the_stream_with_the_prefix():
    buf = io.StringIO()
    p = LogProgress(buf)
    p.start(3, ["a"])
    p.scene_done("b", "generated", 1.234, 2, 3)
    p.line("hello")
    p.step("loss=1.0")  # no bar: nothing
    p.finish(_Report())
    assert buf.getvalue().splitlines() == ["gi-bench: [1/3] a already complete, skipped",
                                           "gi-bench: [2/3] b generated in 1.23 s", "gi-bench: hello",
                                           "gi-bench: 2 scenes done"]
    plain = io.StringIO()
    LogProgress(plain, prefix="").start(5, 2)  # a count of skipped items: no lines
    assert plain.getvalue() == ""


def test_quiet_default_bar_text_and_auto_choice(capsys):
    q = Progress()
    q.start(2, ["a"])
    q.scene_done("a", "generated", 0.1, 1, 2)
    q.line("x")
    q.finish(_Report())
    q.close()
    assert capsys.readouterr().err == ""
    assert bar(3, 7) == "[#########-----------] 3/7" and bar(0, 0, width=4) == "[----] 0/0"
    assert isinstance(auto_progress(False), LogProgress)
    chosen = auto_progress(True, unit="step", desc=None)
    assert isinstance(chosen, TqdmProgress) and (chosen.unit, chosen.desc) == ("step", None)


def test_tqdm_bar_counts_steps_and_writes_lines_to_stderr(capsys):
    p = TqdmProgress(unit="step", desc=None)
    p.start(4, 1)
    p.step("loss=0.5000")
    p.line("validated")
    assert p.bar.n == 2 and p.bar.postfix == "loss=0.5000"
    p.finish(_Report())
    p.close()
    err = capsys.readouterr().err
    assert "gi-bench: validated" in err and "2/4" in err and err.rstrip().endswith("gi-bench: 2 scenes done")
