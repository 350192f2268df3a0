"""The mission model, building it from a Route, .plan/WPL files and exports."""
