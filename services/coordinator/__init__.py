"""The coordinator: decides when to assist (manual, geometry or affect policy), asks perception for the target,
asks the arm controller for the approach, and follows each assist episode to its end (`node.Coordinator`)."""
