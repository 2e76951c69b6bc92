# the same human demonstrations as Minari datasets (local folder or downloaded through minari)
name: human
source: file
path: D4RL/${task.name}/human-v2
