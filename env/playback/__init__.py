"""Episode playback: recording, replay in sumo-gui, rendering and the replay command."""
