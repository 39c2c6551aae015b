"""Fixtures of the serial-link tests: a board on a pty, and a link to it."""
from __future__ import annotations

import pytest

from tests.serial.board import Board, KINDS
from worm_ros.pump_link import LinkConfig, PumpLink


@pytest.fixture(params=KINDS)
def board_kind(request) -> str:
    return request.param


@pytest.fixture
def make_board(tmp_path):
    boards = []

    def make(kind: str = 'emu', *args: str) -> Board:
        board = Board(kind, tmp_path / f'tty{len(boards)}', *args)
        boards.append(board)
        return board
    yield make
    for board in boards:
        board.close()


@pytest.fixture
def make_link():
    links = []

    def make(port, on_telemetry=None, **overrides) -> PumpLink:
        link = PumpLink(LinkConfig(port=str(port), **overrides),
                        on_telemetry=on_telemetry).start()
        links.append(link)
        return link
    yield make
    for link in links:
        link.close()
