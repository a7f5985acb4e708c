"""Combined dataset dir: symlinks to episodes of several datasets + a merged manifest."""
import json
import os
import sys

out, dirs = sys.argv[1], sys.argv[2:]
os.makedirs(out, exist_ok=True)
eps, info = [], None
for d in dirs:
    m = json.load(open(os.path.join(d, "manifest.json")))
    info = info or m["info"]
    for e in m["episodes"]:
        dst = os.path.join(out, e["file"])
        if not os.path.exists(dst):
            os.symlink(os.path.abspath(os.path.join(d, e["file"])), dst)
        eps.append(e)
json.dump({"format_version": 1, "writer_version": m["writer_version"], "info": dict(info, merged_from=dirs), "episodes": eps}, open(os.path.join(out, "manifest.json"), "w"), indent=1)
print(len(eps), "episodes")
