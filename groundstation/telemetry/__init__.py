"""Flight recordings: the Rerun sink (``rerun_sink``, the only rerun importer) and their reader."""

APPLICATION_ID = "secure_relay_sitl"
