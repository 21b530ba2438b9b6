import pytest

from risky_envs.maps import LAYOUTS, MOVES


@pytest.mark.parametrize("layout_id", sorted(LAYOUTS))
def test_risky_path_is_shorter_and_safe_path_avoids_risk(layout_id):
    layout = LAYOUTS[layout_id]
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
