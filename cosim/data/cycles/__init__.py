"""Standard driving cycles (CSV time_s,speed_kmh); see SOURCES.md here and cosim.profiles.cycles."""
