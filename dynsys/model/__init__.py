"""The hybrid system: modes, take-off window, phase reduction, heyoka expressions, result records."""
