"""Leader-follower formation: virtual robot, error dynamics, follower controllers, chain deployment."""
