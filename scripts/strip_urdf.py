#!/usr/bin/env python3
"""Strip a URDF to what the dynamics need: drop <visual>, <collision> and <gazebo> elements
(mesh references, simulator plugins) and keep everything else byte for byte.

    scripts/strip_urdf.py IN.urdf OUT.urdf "source line for the header comment"

How robots/panda.urdf and robots/ur5.urdf were made (robots/README.md has the commands).
"""
import re
import sys

src, dst, note = sys.argv[1], sys.argv[2], sys.argv[3]
text = open(src, encoding="utf-8").read()
for tag in ("visual", "collision", "gazebo"):
    text = re.sub(rf"[ \t]*<{tag}\b[^>]*?/>[ \t]*\n?", "", text, flags=re.S)
    text = re.sub(rf"[ \t]*<{tag}\b.*?</{tag}>[ \t]*\n?", "", text, flags=re.S)
assert "mesh" not in text, "a mesh reference is left"
header = f"<!-- {note}\n     Stripped by scripts/strip_urdf.py: <visual>, <collision> and <gazebo> removed. -->\n"
text = re.sub(r"(<robot\b)", header + r"\1", text, count=1)
open(dst, "w", encoding="utf-8").write(text)
