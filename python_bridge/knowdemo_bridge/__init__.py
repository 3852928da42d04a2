"""knowdemo_bridge: the Python side of knowdemo's embedded bridge (placeholder; the lead's version wins at merge)."""
