"""One table row from a run directory's summary.json (for scripts/safety.sh and
scripts/rates.sh): python3 summary_row.py NAME DIR, or --header."""
import json
import sys

HEADER = ("run", "coll r-r", "coll r-o", "coll r-t", "coll btw", "clr r-r", "clr r-o", "filter", "escape", "brake", "guard", "(6)/(11)/(10)/(14)/(18)", "verdict", "wall")


def fmt(cells):
    widths = (34, 9, 9, 9, 9, 8, 8, 9, 7, 7, 8, 32, 10, 7)
    out = []
    for i, (c, w) in enumerate(zip(cells, widths)):
        out.append(f"{c:<{w}}" if i in (0, 11, 12) else f"{c:>{w}}")
    return " ".join(out)


def row(name, d):
    try:
        s = json.load(open(d + "/summary.json"))
    except Exception as e:  # a run that wrote no summary is a row too
        return f"{name:<34} no summary.json ({e})"
    v, x, f = s["violations"], s["extremes"], s["safety"]
    paper = f'{v["distance_6"]}/{v["angle_11"]}/{v["closing_angle_10"]}/{v["funnel_14"]}/{v["obstacle_18"]}'
    clear = lambda k: x[k]["value"] if x[k]["value"] is not None else float("inf")
    # Summaries written before the target and between-step checks have neither count.
    return fmt((name, v["collision_robots"], v["collision_obstacles"], v.get("collision_target", "-"),
                v.get("collision_between_steps", "-"), f'{clear("min_clearance_robots"):.3f}',
                f'{clear("min_clearance_obstacles"):.3f}', f["filter_steps"], f.get("search_steps", "-"), f["brake_steps"], f["guard_steps"],
                paper, s["verdict"], f'{s["wall_seconds"]:.1f}'))


if __name__ == "__main__":
    print(fmt(HEADER) if sys.argv[1] == "--header" else row(sys.argv[1], sys.argv[2]))
