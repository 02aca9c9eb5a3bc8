"""Progress reporting for long training runs: a tiny protocol, a silent default and a rich progress bar."""

from __future__ import annotations

from typing import Any, Protocol


class Reporter(Protocol):
    """What the training loop tells its caller; every method is optional work for the implementation."""

    def start_phase(self, name: str, epochs: int, steps_per_epoch: int) -> None: ...

    def advance(self, steps: int = 1) -> None: ...

    def end_epoch(self, name: str, epoch: int, summary: dict[str, Any]) -> None: ...

    def end_phase(self, name: str) -> None: ...


class SilentReporter:
    """Reports nothing (library default, tests)."""

    def start_phase(self, name: str, epochs: int, steps_per_epoch: int) -> None:
        return None

    def advance(self, steps: int = 1) -> None:
        return None

    def end_epoch(self, name: str, epoch: int, summary: dict[str, Any]) -> None:
        return None

    def end_phase(self, name: str) -> None:
        return None


class RichReporter:
    """One rich progress bar per phase (steps, elapsed, remaining) with the latest validation figures."""

    def __init__(self, console: Any | None = None) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.console = console or Console(stderr=True)
        self.progress = Progress(
            TextColumn("[bold]{task.description:<12}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TimeRemainingColumn(), TextColumn("{task.fields[status]}"), console=self.console,
        )
        self.task: Any = None

    def __enter__(self) -> "RichReporter":
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def start_phase(self, name: str, epochs: int, steps_per_epoch: int) -> None:
        self.task = self.progress.add_task(name, total=max(1, epochs * steps_per_epoch), status="")

    def advance(self, steps: int = 1) -> None:
        if self.task is not None:
            self.progress.advance(self.task, steps)

    def end_epoch(self, name: str, epoch: int, summary: dict[str, Any]) -> None:
        if self.task is None:
            return
        parts = [f"ep {epoch}"]
        if "val_mean_error_m" in summary:
            parts.append(f"val {summary['val_mean_error_m']:.1f} m")
        if "val_loss" in summary:
            parts.append(f"loss {summary['val_loss']:.4g}")
        if summary.get("improved"):
            parts.append("*")
        self.progress.update(self.task, status="  ".join(parts))

    def end_phase(self, name: str) -> None:
        if self.task is not None:
            task = self.progress.tasks[-1]
            self.progress.update(self.task, completed=task.total)
        self.task = None
