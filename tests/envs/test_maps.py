import pytest

from risky_envs.maps import LAYOUTS, LAYOUTS_V1, MAP_SETS, MOVES

ALL_LAYOUTS = [(maps, k) for maps in sorted(MAP_SETS) for k in sorted(MAP_SETS[maps])]


@pytest.mark.parametrize(("maps", "layout_id"), ALL_LAYOUTS)
def test_risky_path_is_shorter_and_safe_path_avoids_risk(maps, layout_id):
    layout = MAP_SETS[maps][layout_id]
    risky, safe = layout.shortest_path(avoid_risky=False), layout.shortest_path(avoid_risky=True)
    assert any(layout.is_risky(c) for c in risky)
    assert not any(layout.is_risky(c) for c in safe)
    assert len(risky) < len(safe)
    for path in (risky, safe):
        assert path[0] == layout.start and path[-1] == layout.goal
        steps = {(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:], strict=False)}
        assert steps <= set(MOVES) and not any(layout.is_wall(c) for c in path)


def test_distances_mark_walls_unreachable():
    layout = LAYOUTS[1]
    dist = layout.distances_to_goal(avoid_risky=False)
    assert all(dist[c] == -1 for c in layout.cells("#"))
    assert dist[layout.goal] == 0 and dist[layout.start] == len(layout.shortest_path(False)) - 1


def _risky_area(layout, seed):
    """The risky cells connected (by moves) to ``seed``."""
    area, frontier = {seed}, [seed]
    while frontier:
        cell = frontier.pop()
        for d_row, d_col in MOVES:
            nxt = (cell[0] + d_row, cell[1] + d_col)
            if nxt not in area and layout.is_risky(nxt):
                area.add(nxt)
                frontier.append(nxt)
    return area


@pytest.mark.parametrize(
    ("layout_id", "risky_steps", "safe_steps", "area_size"), [(1, 8, 14, 15), (2, 9, 19, 12), (3, 9, 17, 12)]
)
def test_v1_short_path_crosses_an_open_risky_area(layout_id, risky_steps, safe_steps, area_size):
    """The paper's picture: an open risky area (>= 9 cells) on the short path, where a random action leads to risky
    cells off the path; a longer noise-free path; both well inside 50 steps and at least one segment (8) long."""
    layout = LAYOUTS_V1[layout_id]
    risky, safe = layout.shortest_path(avoid_risky=False), layout.shortest_path(avoid_risky=True)
    assert (len(risky) - 1, len(safe) - 1) == (risky_steps, safe_steps)
    assert 8 <= risky_steps < safe_steps <= 25
    on_path = [c for c in risky if layout.is_risky(c)]
    area = _risky_area(layout, on_path[0])
    assert area == set(layout.risky_cells) and len(area) == area_size >= 9  # one open area, all of it
    off_path = area - set(risky)
    assert len(off_path) >= len(on_path)
    side_steps = [c for c in on_path if any((c[0] + dr, c[1] + dc) in off_path for dr, dc in MOVES)]
    assert len(side_steps) >= len(on_path) - 1  # from (nearly) every risky cell of the path noise leads off it


def test_v0_maps_are_unchanged():
    """The v0 maps back published v0 datasets: their rows must never change."""
    assert LAYOUTS[1].rows[3:6] == ("#.#...#G#", "#.#.#.#x#", "#S....xx#")
    assert [len(LAYOUTS[k].risky_cells) for k in (1, 2, 3)] == [3, 4, 7]
