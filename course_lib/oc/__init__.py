"""Optimal control: Pinocchio models, a differentiable simulator and trajectory optimization.

- :mod:`.models`: the cart-pole and the pendulum built in code;
- :mod:`.simulator`: semi-implicit Euler on ``pin.aba`` with dry friction, and its Jacobians;
- :mod:`.adjoint`: the loss ``||q_T - q_target||^2 + alpha ||u||^2`` and its gradient (backward pass);
- :mod:`.batched`: the cart-pole in closed form, batched over samples (for zero-order smoothing);
- :mod:`.tasks`: ready-made tasks (smooth and dry-friction cart-pole, swing-up, pendulum);
- :mod:`.optimize`: gradient descent and Adam on the control sequence;
- :mod:`.gauss_newton`: Gauss-Newton (Levenberg-Marquardt) on the same least-squares loss.
"""
