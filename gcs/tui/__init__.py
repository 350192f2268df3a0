"""The spray-gcs terminal UI (Textual): `gcs tui`. Import gcs.tui.app for SprayGcsApp."""
