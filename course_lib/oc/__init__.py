"""Optimal control: Pinocchio models, a differentiable simulator, trajectory optimization, LQR, DDP.

- :mod:`.models`: the cart-pole and the pendulum built in code;
- :mod:`.simulator`: semi-implicit Euler on ``pin.aba`` with dry friction, and its Jacobians;
- :mod:`.adjoint`: the loss ``||q_T - q_target||^2 + alpha ||u||^2`` and its gradient (backward pass);
- :mod:`.batched`: the cart-pole in closed form, batched over samples (for zero-order smoothing);
- :mod:`.tasks`: ready-made tasks (smooth and dry-friction cart-pole, swing-up, pendulum);
- :mod:`.optimize`: gradient descent and Adam on the control sequence;
- :mod:`.gauss_newton`: Gauss-Newton (Levenberg-Marquardt) on the same least-squares loss;
- :mod:`.lqr`: linearization about upright (Pinocchio derivatives, finite differences), the
  discrete Riccati equation, and LQR balancers of the cart-pole and the Upkie-like model;
- :mod:`.ddp`: box-constrained DDP (control limits, Tassa et al. 2014) on the swing-up and the
  Upkie-like model;
- :mod:`.mpc`: receding-horizon MPC, the box DDP re-solved at every control step from the shifted
  plan (the dry-friction cart-pole under a friction mismatch, the Upkie-like balancer).
"""
