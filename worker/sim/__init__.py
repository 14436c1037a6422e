"""PyBullet task world: scene, gripper URDF, cameras, env, outcome classifier."""
