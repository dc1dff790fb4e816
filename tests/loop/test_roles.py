"""The roles' object lookup: generated ids and imported folders (loop.objects) by id."""

from __future__ import annotations

import json
import shutil


def test_roles_find_imported_objects_by_their_id(tmp_path):
    from dextog_dist.loop.roles import _Objects
    from dextog_dist.objects.export import generated_object

    src = tmp_path / "my_pen"
    shutil.copytree(generated_object("pen", 3), src)
    parts = json.loads((src / "parts.json").read_text())
    parts["id"] = "my_pen"
    (src / "parts.json").write_text(json.dumps(parts))
    objects = _Objects([str(src)])
    assert objects("my_pen").id == "my_pen" and objects("my_pen").family == "pen"
    assert objects("bottle_000").id == "bottle_000"  # generated ids still resolve
