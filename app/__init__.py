"""The configurator (viser), its headless session, the CLI and the report."""
