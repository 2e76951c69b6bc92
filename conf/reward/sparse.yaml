# the paper's indicator of task completion: 1 at a step where the goal holds
type: sparse
