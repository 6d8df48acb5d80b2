"""The one place that constructs screens (the model is arcade's ``Window.show_view``).

A screen asks :class:`Navigator` (``app.nav``) for where it wants to go, "the
results of this session" or "the main menu", and never imports another
screen; the navigator builds the screen and puts it on the app's scene stack.
Screens are in ``game/ui/screens/``, one file each.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any  # Any: summaries (JSON)

from game.runtime.build import SessionStartError, build_session
from game.runtime.options import SessionOptions
from game.runtime.session import Session
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.scenes import GuiScene, Host, Playing, Scene, SceneStack
from game.ui.screens.console import ConsoleWindow, open_console
from game.ui.screens.history import HistoryScene
from game.ui.screens.main_menu import MainMenu
from game.ui.screens.pause import PauseOverlay
from game.ui.screens.plan import PlanScene
from game.ui.screens.plan_editor import PlanEditorScene
from game.ui.screens.play import PlayScene
from game.ui.screens.presets import PresetsScene
from game.ui.screens.results import ResultsScene
from game.ui.screens.settings_menu import SettingsMenu
from game.ui.screens.therapist import TherapistOverlay
from levels.base import LevelSpec


class Navigator:
    """Builds and shows the app's screens (see the module docstring).

    Args:
        app: the app whose scene stack the screens go on.
    """

    def __init__(self, app: Host) -> None:
        self.app = app

    @property
    def stack(self) -> SceneStack:
        return self.app.stack

    def _show(self, scene: Scene, *, replace: bool = True) -> Scene:
        if replace and self.stack:
            return self.stack.replace(scene)
        return self.stack.push(scene)

    def main_menu(self, choice: MenuChoice | None = None) -> None:
        self._show(MainMenu(choice=choice))

    def play(
        self,
        options: SessionOptions,
        *,
        session: Session | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> Session:
        """Switch to the play scene of a session; the one way into a game.

        Builds the session from ``options`` on the app's clock unless
        ``session`` (already built) is given, makes the game's view, and
        replaces the top scene (the menu, the results screen) by the play
        scene; ``choice`` is the menu choice the results screen returns to,
        ``plan_next`` where the results of a plan step lead. Raises what
        :func:`~game.runtime.build.build_session` raises, or
        :class:`~game.runtime.build.SessionStartError` when the game's view
        cannot be made (the session is then finished as aborted).
        """
        if session is None:
            session = build_session(options, clock=self.app.clock)
        try:
            view = session.spec.make_view(session.config)
        except Exception as exc:  # a broken game package must not take the menu down
            session.finish("aborted")
            raise SessionStartError(f"{session.spec.title}: {exc}") from exc
        self._show(
            PlayScene(
                options,
                session=session,
                view=view,
                choice=choice,
                instructions=True,
                plan_next=plan_next,
            )
        )
        return session

    def results(
        self,
        summary: Mapping[str, Any],
        *,
        options: SessionOptions | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> None:
        self._show(ResultsScene(summary, options=options, choice=choice, plan_next=plan_next))

    def plan(
        self,
        subject: str,
        *,
        choice: MenuChoice | None = None,
        rest_s: float = 0.0,
        replace: bool = False,
    ) -> None:
        self._show(PlanScene(subject, rest_s=rest_s, choice=choice), replace=replace)

    def history(self, subject: str, game: str | None = None) -> None:
        self._show(HistoryScene(subject, game), replace=False)

    def plan_editor(self, subject: str, *, choice: MenuChoice | None = None) -> None:
        self._show(PlanEditorScene(subject, choice=choice), replace=False)

    def presets(self, subject: str, game: str | None = None) -> None:
        self._show(PresetsScene(subject, game), replace=False)

    def settings(self, spec: LevelSpec, subject: str | None = None) -> None:
        self._show(SettingsMenu(spec, subject=subject), replace=False)

    def pause(self, play: Playing) -> GuiScene:
        return PauseOverlay(play)

    def therapist(self, play: Playing) -> GuiScene:
        return TherapistOverlay(play)

    def open_console(self, mode: str | None) -> tuple[str, ConsoleWindow | None, str | None]:
        """The therapist console for ``--console`` ``mode`` (see
        :func:`game.ui.screens.console.open_console`)."""
        return open_console(self.app, mode)
