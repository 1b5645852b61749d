"""The lean learner step: ``Learner.update``'s arithmetic on plain tensors, op for op.

``Learner.update(batch)`` runs a replay batch through TensorDicts, ``GDQNLoss.forward``,
``torch.nn.utils.clip_grad_norm_``, ``torch.optim.Adam.step`` and the target updater; at the
paper's 2 x 64 MLP and batch 128 most of its time is the Python and the dispatch around a few
dozen small kernels (TensorDict lookups, nn.Module calls, the optimizer's grouping and checks, 36
replay keys gathered where the loss reads 7, one kernel per parameter in Adam). ``LeanSteps``
runs k updates with the same arithmetic on plain tensors:

* replay: the sampler's own draw (one ``torch.randint`` for the k minibatches, as
  ``buffer.sample(k * B)``), then only the 7 tensors the loss reads, gathered from the storage
  (``index_select``); the uint8 grids stacked once, cast to float32 per minibatch (a cast is
  exact); ``gamma * (1 - terminated)`` is one elementwise product for all k;
* loss: ``GDQNLoss.forward``'s kernels (each ``GoalQNet`` layer as the call its ``forward``
  makes; no ``td_error``: the batch is thrown away); the target network's forward runs once over
  the minibatches between two hard target copies instead of once per minibatch (larger matrix
  products, the same bits per row);
* backward: for an MLP (Linear and ReLU layers, l2 or smooth_l1 loss) by hand, the kernels the
  autograd engine's nodes run, called directly, each gradient written into the flat Adam's buffer
  (``_loss_and_grads``); for a CNN, and for Adam's first step, through the autograd engine;
* clipping: ``clip_grad_norm_(foreach=True)``'s kernels (per-gradient norms, the norm of their
  stack, the clamped ratio), the scaling on a flat copy of the gradients;
* Adam: ``_multi_tensor_adam``'s kernels in its order (no capturable, amsgrad, weight decay or
  maximize), each run once over flat copies of the parameters, gradients and moments instead of
  once per parameter (``_FlatAdam``);
* target: ``HardUpdate.step`` only when it copies (the counter otherwise), ``SoftUpdate.step``
  every step;
* the losses: one ``tolist`` per k minibatches instead of one ``float`` each.

Weights, target weights, optimizer state, gradients, updater counter, losses and the RNG stream
come out bit-identical to ``Learner.update`` on the same draws (``tests/test_agents_lean.py``).
``LeanSteps.of`` returns None where a piece is not the plain one (a HER or prioritised buffer,
replay transforms, a Q actor that is not ``make_qvalue_actor``'s, loss masks or priority weights
in the storage, an optimizer other than foreach Adam as above, hooks on the network or the
optimizer); the trainer then runs ``Learner.update`` as before. Off the CPU, or before Adam's
first step, each step ends with ``Adam.step`` itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

try:
    from torch.autograd.graph import _engine_run_backward
except ImportError:  # older torch: Tensor.backward
    _engine_run_backward = None  # type: ignore[assignment]
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.objectives import HardUpdate, SoftUpdate
from torchrl.objectives.utils import distance_loss

from goalrl.agents.networks import GOAL_KEY, STATE_KEY, GoalQNet

if TYPE_CHECKING:
    from goalrl.agents.trainer import Learner

Op = tuple[Any, tuple[Any, ...]]


def _layer_op(m: torch.nn.Module) -> Op | None:
    """(function, extra arguments) computing ``m.forward(x)`` as ``function(x, *extra)``: the
    call its ``forward`` makes, or None for a layer of another kind."""
    if type(m) is torch.nn.Linear:
        return torch._C._nn.linear, (m.weight, m.bias)  # Linear.forward: F.linear
    if type(m) is torch.nn.ReLU:
        return (torch.relu_ if m.inplace else torch.relu), ()  # F.relu
    if type(m) is torch.nn.Conv2d and m.padding_mode == "zeros":  # Conv2d._conv_forward
        return torch.conv2d, (m.weight, m.bias, m.stride, m.padding, m.dilation, m.groups)
    if type(m) is torch.nn.Flatten:
        return torch.flatten, (m.start_dim, m.end_dim)
    return None


def _plain_body(net: torch.nn.Module) -> list[Op] | None:
    """The layers of a ``GoalQNet`` as the calls their ``forward`` makes (``GoalQNet.forward``
    minus the reshapes that change nothing), or None where a layer is of another kind or a hook
    would run."""
    if type(net) is not GoalQNet or type(net.body) is not torch.nn.Sequential:
        return None
    from torch.nn.modules import module as nn_module

    modules = [net, net.body, *net.body]
    if any(m._forward_hooks or m._forward_pre_hooks or m._backward_hooks or m._backward_pre_hooks
           for m in modules) or (
            nn_module._global_forward_hooks or nn_module._global_forward_pre_hooks
            or nn_module._global_backward_hooks or nn_module._global_backward_pre_hooks):
        return None
    ops = [_layer_op(m) for m in net.body]
    return None if any(op is None for op in ops) else ops  # type: ignore[return-value]


def _run(body: list[Op], x: Tensor) -> Tensor:
    for fn, extra in body:
        x = fn(x, *extra)
    return x


def _plain_adam(optim: torch.optim.Optimizer) -> bool:
    """Whether ``optim`` is one-group foreach Adam whose step ``_FlatAdam`` replays exactly."""
    from torch.optim import optimizer as opt_module

    if type(optim) is not torch.optim.Adam or len(optim.param_groups) != 1:
        return False
    g = optim.param_groups[0]
    plain = (g["foreach"] is True and not g["fused"] and not g["amsgrad"] and not g["maximize"]
             and not g["capturable"] and not g["differentiable"] and g["weight_decay"] == 0
             and not isinstance(g["lr"], Tensor) and not any(isinstance(b, Tensor) for b in g["betas"]))
    hooks = (optim._optimizer_step_pre_hooks or optim._optimizer_step_post_hooks
             or opt_module._global_optimizer_pre_hooks or opt_module._global_optimizer_post_hooks)
    params = g["params"]
    same = all(p.device == params[0].device and p.dtype == params[0].dtype and not p.is_complex()
               for p in params)
    return plain and not hooks and same and getattr(optim, "grad_scale", None) is None \
        and getattr(optim, "found_inf", None) is None


class LeanSteps:
    """k learner steps of a ``Learner`` on minibatches drawn from a uniform replay buffer."""

    def __init__(self, learner: Learner, buffer: TensorDictReplayBuffer, body: list[Op],
                 target_body: list[Op]) -> None:
        self.learner, self.buffer = learner, buffer
        self.body, self.target_body = body, target_body
        self.keys = list(learner.loss.value_network.in_keys)
        self.params = list(learner.optim.param_groups[0]["params"])
        self.by_hand = _by_hand_layers(body, self.params, learner.loss.loss_function)
        # the target forward over several minibatches at once only without convolutions: an MLP's
        # time is per call, a CNN's is arithmetic (2048 rows of its activations, 25 MB at the
        # tables' grids, spill the cache: measured no faster)
        self.target_rows = all(fn is not torch.conv2d for fn, _ in target_body)

    @classmethod
    def of(cls, learner: Learner, buffer: Any) -> LeanSteps | None:
        """The lean steps of ``learner`` on ``buffer``, or None where one piece is not plain."""
        loss = learner.loss
        if type(buffer) is not TensorDictReplayBuffer or type(buffer._sampler) is not RandomSampler:
            return None
        if getattr(buffer, "_sample_unit", None) is not None or (
                buffer._transform is not None and len(buffer._transform)):
            return None
        storage = buffer._storage
        if type(storage) is not LazyTensorStorage or not storage.initialized or storage.ndim != 1:
            return None
        net = loss._plain_net()
        body = _plain_body(net) if net is not None else None
        if body is None or loss.action_space != "categorical":
            return None
        target_body = _plain_body(loss._target_net())
        if target_body is None or not _plain_adam(learner.optim):
            return None
        keys = storage._storage.keys(True, True)
        if any(k in keys for k in loss._special_keys()):
            return None
        if list(loss.value_network.in_keys) not in ([STATE_KEY, GOAL_KEY], [STATE_KEY]):
            return None
        if type(learner.updater) not in (HardUpdate, SoftUpdate):
            return None
        optim_params = learner.optim.param_groups[0]["params"]
        if [id(p) for p in optim_params] != [id(p) for p in loss.parameters()]:
            return None
        return cls(learner, buffer, body, target_body)

    def _inputs(self, data: dict[Any, Tensor], prefix: tuple[str, ...], net: Any) -> Tensor:
        """``GoalQNet.forward``'s input of all k minibatches: the grids cast, stacked, flattened."""
        grids = [data[(*prefix, k)] for k in self.keys]
        if not net.use_goal:
            grids = grids[:1]
        # stacked as uint8 here, cast per minibatch (``_loss``): the same floats as casting then
        # stacking (a uint8 -> float32 cast is exact), and each minibatch's floats still in cache
        x = torch.stack(grids, dim=-3)
        return x.flatten(1) if net.arch == "mlp" else x

    def _draw(self, batch_size: int, k: int) -> tuple[Tensor, ...]:
        """One replay draw of ``batch_size * k`` (the sampler's own ``randint``): the k
        minibatches' (inputs, next inputs, actions [kB, 1], rewards, gamma * (1 - terminated)),
        end to end (minibatch i is rows ``i * batch_size`` on)."""
        loss, storage = self.learner.loss, self.buffer._storage
        index, _ = self.buffer._sampler.sample(storage, batch_size * k)
        td, tk = storage._storage, loss.tensor_keys
        keys = [*[(key,) for key in self.keys], *[("next", key) for key in self.keys],
                (tk.action,), ("next", tk.reward), ("next", tk.terminated)]
        data = {key: torch.index_select(td.get(key), 0, index) for key in keys}
        x = self._inputs(data, (), loss._plain_net())
        nx = self._inputs(data, ("next",), loss._target_net())
        action = data[(tk.action,)].unsqueeze(-1)
        discount = loss.value_estimator.gamma * (~data[("next", tk.terminated)]).int()
        return x, nx, action, data[("next", tk.reward)], discount

    def _next_q(self, nx: Tensor, start: int, k: int, batch_size: int) -> list[Tensor]:
        """The target network's Q values of minibatch ``start`` and, for an MLP, of those after
        it up to the step whose target update changes the network (a hard copy; a soft update
        changes it every step), in one forward over their rows. A row's output takes the same
        bits whatever rows the matrix product has beside it (measured for MKL's and oneDNN's CPU
        kernels at these shapes; ``tests/test_agents_lean.py`` checks the whole against
        ``Learner.update``)."""
        n = _unchanged_target_steps(self.learner.updater, k - start) if self.target_rows else 1
        with torch.no_grad():
            rows = nx[start * batch_size:(start + n) * batch_size].to(torch.float32)
            return list(_run(self.target_body, rows).split(batch_size))

    def _loss(self, x: Tensor, nx: Tensor, action: Tensor, reward: Tensor, discount: Tensor,
              next_q: Tensor) -> Tensor:
        """``GDQNLoss.forward``'s loss of one minibatch (``td_error`` not computed), given the
        target network's Q values of its next inputs (``_next_q``)."""
        q = _run(self.body, x.to(torch.float32))
        pred = torch.gather(q, -1, action).squeeze(-1)
        with torch.no_grad():
            target = self._td_target(nx, reward, discount, next_q)
        return distance_loss(pred, target, self.learner.loss.loss_function).mean()

    def _td_target(self, nx: Tensor, reward: Tensor, discount: Tensor, next_q: Tensor) -> Tensor:
        """The loss's TD(0) target ``r + gamma (1 - terminated) max_a' Q_target(s', a')`` (double
        DQN: the online network picks a'), under ``no_grad``."""
        if self.learner.loss.double_dqn:
            chosen = _run(self.body, nx.to(torch.float32)).argmax(-1, keepdim=True)
            next_value = torch.gather(next_q, -1, chosen)
        else:
            next_value = next_q.max(-1, keepdim=True).values
        return (reward + discount * next_value).squeeze(-1)

    def _loss_and_grads(self, x: Tensor, nx: Tensor, action: Tensor, reward: Tensor,
                        discount: Tensor, next_q: Tensor, grads: list[Tensor]) -> Tensor:
        """``_loss`` and its backward for an MLP of Linear and ReLU layers, without the autograd
        engine (under ``no_grad``): the kernels its nodes run, on the same operands, so the same
        bits (``tests/test_agents_lean.py``): the mean's ``grad / numel``, ``mse_loss_backward``
        (or ``smooth_l1_loss_backward``), gather's ``scatter_add_`` into zeros, per Linear
        ``addmm``'s ``grad.t() @ input`` (its weight is the transposed ``mat2``) and the bias's
        sum over the batch, ``grad @ weight`` for its input, ReLU's ``threshold_backward``. The
        gradients are written into ``grads`` (views of the flat Adam's buffer, in ``params``'s
        order); the first layer's input gets none."""
        loss = self.learner.loss
        acts = [x.to(torch.float32)]  # acts[j]: the input of layer j
        for fn, extra in self.body:
            acts.append(fn(acts[-1], *extra))
        q = acts[-1]
        pred = torch.gather(q, -1, action).squeeze(-1)
        target = self._td_target(nx, reward, discount, next_q)
        per = distance_loss(pred, target, loss.loss_function)
        value = per.mean()
        d = torch.ones_like(value).expand(per.shape) / per.numel()
        if loss.loss_function == "l2":
            d = torch.ops.aten.mse_loss_backward(d, pred, target, 0)
        else:
            d = torch.ops.aten.smooth_l1_loss_backward(d, pred, target, 0, 1.0)
        d = torch.zeros_like(q).scatter_add_(-1, action, d.unsqueeze(-1))
        for j in range(len(self.body) - 1, -1, -1):
            slots = self.by_hand[j]  # type: ignore[index]
            if slots is None:  # a ReLU: its output is acts[j + 1]
                d = torch.ops.aten.threshold_backward(d, acts[j + 1], 0)
                continue
            weight = self.body[j][1][0]
            torch.mm(d.t(), acts[j], out=grads[slots[0]])
            torch.sum(d, 0, out=grads[slots[1]])
            if j:
                d = torch.mm(d, weight)
        return value

    def run(self, batch_size: int, k: int) -> list[float]:
        """k updates of ``batch_size`` (one draw of ``batch_size * k``, then k slices); the losses."""
        learner, params = self.learner, self.params
        draw = self._draw(batch_size, k)
        x, nx, action, reward, discount = (t.split(batch_size) for t in draw)
        batches = zip(x, nx, action, reward, discount, strict=True)
        adam, flat = _FlatAdam.of(learner.optim, params, k), True
        losses: list[Tensor] = []
        next_qs: list[Tensor] = []
        try:
            for i, batch in enumerate(batches):
                if i == len(next_qs):  # the target changed (or this is the first step)
                    next_qs += self._next_q(draw[1], i, k, batch_size)
                if adam is not None and self.by_hand is not None:  # the MLP's backward by hand
                    with torch.no_grad():
                        value = self._loss_and_grads(*batch, next_qs[i], adam.grad_views)
                        adam.step(adam.grad_views, 10.0)
                else:
                    value, adam, flat = self._autograd_step(batch, next_qs[i], adam, flat, k)
                _target_step(learner.updater)
                learner.steps += 1
                losses.append(value.detach())
        finally:
            if adam is not None:
                adam.close()
        return torch.stack(losses).tolist() if losses else []

    def _autograd_step(self, batch: tuple[Tensor, Tensor, Tensor, Tensor, Tensor], next_q: Tensor,
                       adam: _FlatAdam | None, flat: bool, k: int,
                       ) -> tuple[Tensor, _FlatAdam | None, bool]:
        """One update through autograd (a CNN, or an MLP before Adam has state): the loss, and
        the flat Adam to go on with (None, and ``flat`` False, once a parameter had no grad)."""
        learner, params = self.learner, self.params
        value = self._loss(*batch, next_q)
        for p in params:
            p.grad = None
        _backward(value)
        with torch.no_grad():
            grads = [p.grad for p in params if p.grad is not None]
            if adam is not None and len(grads) < len(params):  # Adam skips such a one
                adam.close(set_grads=False)
                adam, flat = None, False
            if adam is None:  # Adam's own step (its first sets its state up)
                _clip(grads, 10.0)
                learner.optim.step()
                adam = _FlatAdam.of(learner.optim, params, k) if flat else None
            else:
                adam.step(grads, 10.0)
        return value, adam, flat


def _by_hand_layers(body: list[Op], params: list[Tensor],
                    loss_function: str) -> list[tuple[int, int] | None] | None:
    """Per layer of an MLP body (Linear, ReLU, ..., Linear, every Linear with a bias), the
    positions of its weight and bias in ``params`` (None for a ReLU); None where the body is not
    such an MLP, its parameters are not exactly ``params`` or the loss is not l2 or smooth_l1
    (``LeanSteps._loss_and_grads`` then is not used)."""
    if loss_function not in ("l2", "smooth_l1") or len(body) % 2 == 0:
        return None
    at = {id(p): i for i, p in enumerate(params)}
    slots: list[tuple[int, int] | None] = []
    for j, (fn, extra) in enumerate(body):
        if j % 2:
            if fn not in (torch.relu, torch.relu_):
                return None
            slots.append(None)
            continue
        if fn is not torch._C._nn.linear or extra[1] is None or extra[0].dim() != 2:
            return None
        if id(extra[0]) not in at or id(extra[1]) not in at:
            return None
        slots.append((at[id(extra[0])], at[id(extra[1])]))
    used = sorted(i for pair in slots if pair is not None for i in pair)
    return slots if used == list(range(len(params))) else None


def _backward(value: Tensor) -> None:
    """``value.backward()`` of a scalar loss: the engine call ``torch.autograd.backward`` makes
    (a ones gradient, no retained graph), without its argument handling."""
    if _engine_run_backward is None:
        value.backward()
    else:
        _engine_run_backward((value,), (torch.ones_like(value),), False, False, (), True, True)


def _clip(grads: list[Tensor], max_norm: float) -> Tensor:
    """``clip_grad_norm_(params, max_norm, foreach=True)``'s clip coefficient (one device and
    dtype: ``_foreach_norm``, the norm of their stack, the clamped ratio); scales ``grads``."""
    coef = _clip_coef(grads, max_norm)
    torch._foreach_mul_(grads, coef)
    return coef


def _clip_coef(grads: list[Tensor], max_norm: float) -> Tensor:
    norms = torch._foreach_norm(grads, 2.0)
    total = torch.linalg.vector_norm(torch.stack(norms), 2.0)
    # max_norm / (total + 1e-6): Tensor.__rtruediv__ is reciprocal() * other
    return torch.clamp((total + 1e-6).reciprocal() * float(max_norm), max=1.0)


def _unchanged_target_steps(updater: Any, remaining: int) -> int:
    """How many of the next ``remaining`` steps use the target network as it is now: up to and
    including the step after which ``HardUpdate`` copies (it copies once ``counter + 1`` reaches
    the interval); one for any other updater (``SoftUpdate`` moves the target every step)."""
    if type(updater) is HardUpdate:
        return min(remaining, max(1, updater.value_network_update_interval - updater.counter))
    return 1


def _target_step(updater: Any) -> None:
    """``updater.step()``: a hard updater's counter alone between copies."""
    if type(updater) is HardUpdate and not updater._copy_due:
        updater.counter += 1
        return
    updater.step()


class _FlatAdam:
    """Foreach Adam's steps (no capturable, amsgrad, weight decay or maximize) over flat copies
    of its moment buffers, for the k steps of one ``LeanSteps.run``.

    ``_multi_tensor_adam`` runs each elementwise kernel once per parameter (on the CPU a loop
    over them); here the parameters, their gradients and both moments are laid end to end in flat
    buffers and each kernel (lerp, mul, addcmul, sqrt, div, add, addcdiv, and the clip's scaling)
    runs once over all of them: the same scalar operands for every element (every parameter's step
    count is the same), elementwise kernels that give the same result at every position
    (``tests/test_agents_lean.py`` checks it), so the same bits. The clip's norms stay per
    gradient, as in ``clip_grad_norm_``. For the k steps the parameters' ``.data`` are views of
    the flat buffer; ``close`` copies parameters, moments and step counts back into their own
    tensors (the optimizer's state and the modules hold the same tensors as before) and leaves
    the clipped gradients in ``.grad``, as ``Adam.step`` after ``clip_grad_norm_`` does."""

    def __init__(self, optim: torch.optim.Optimizer, params: list[Tensor], t: float) -> None:
        self.optim, self.params, self.t = optim, params, t
        states = [optim.state[p] for p in params]
        self.exp_avgs = [s["exp_avg"] for s in states]
        self.exp_avg_sqs = [s["exp_avg_sq"] for s in states]
        self.state_steps = [s["step"] for s in states]
        sizes = [p.numel() for p in params]
        self.exp_avg = torch.cat([e.reshape(-1) for e in self.exp_avgs])
        self.exp_avg_sq = torch.cat([e.reshape(-1) for e in self.exp_avg_sqs])
        self.grad = torch.empty_like(self.exp_avg)
        self.denom = torch.empty_like(self.exp_avg)

        def views(flat: Tensor) -> list[Tensor]:
            return [v.view_as(p) for v, p in zip(flat.split(sizes), params, strict=True)]

        self.grad_views = views(self.grad)
        # the parameters too, for the k steps: their tensors' data moves into one flat buffer
        self.param_data = [p.data for p in params]
        self.param = torch.cat([d.reshape(-1) for d in self.param_data])
        for p, v in zip(params, views(self.param), strict=True):
            p.data = v
        self.stepped = False

    @classmethod
    def of(cls, optim: torch.optim.Optimizer, params: list[Tensor], k: int) -> _FlatAdam | None:
        """The flat steps of ``optim`` (every parameter with its state, step counts equal and on
        the CPU, as Adam keeps them without capturable), or None before Adam's first step."""
        states = [optim.state.get(p, {}) for p in params]
        if not params or any(len(s) == 0 for s in states):
            return None
        steps = [s["step"] for s in states]
        if any(not s.is_cpu or s.dtype != torch.float32 for s in steps):
            return None
        t = steps[0].item()
        # float32 counts are exact below 2**24; the same count for every parameter
        if t + k >= 2 ** 24 or any(s.item() != t for s in steps):
            return None
        if any(p.dtype != torch.float32 or p.device.type != "cpu" or not p.is_contiguous()
               for p in params):
            return None
        if any(not s["exp_avg"].is_contiguous() or not s["exp_avg_sq"].is_contiguous() for s in states):
            return None
        return cls(optim, params, t)

    def step(self, grads: list[Tensor], max_norm: float) -> None:
        """Clip ``grads`` (the parameters' ``.grad``, or ``grad_views`` already filled) and take
        one Adam step."""
        coef = _clip_coef(grads, max_norm)
        g = self.grad
        if grads is not self.grad_views:
            torch.cat([x.reshape(-1) for x in grads], out=g)
        g.mul_(coef)  # clip_grad_norm_'s _foreach_mul_
        group = self.optim.param_groups[0]
        beta1, beta2 = group["betas"]
        lr, eps = group["lr"], group["eps"]
        self.stepped = True
        self.t += 1.0  # _foreach_add_(state_steps, 1), written back by close()
        self.exp_avg.lerp_(g, 1 - beta1)
        self.exp_avg_sq.mul_(beta2)
        self.exp_avg_sq.addcmul_(g, g, value=1 - beta2)
        bias_correction1 = 1 - beta1 ** self.t
        bias_correction2 = 1 - beta2 ** self.t
        step_size = (lr / bias_correction1) * -1
        torch.sqrt(self.exp_avg_sq, out=self.denom)
        self.denom.div_(bias_correction2 ** 0.5)
        self.denom.add_(eps)
        self.param.addcdiv_(self.exp_avg, self.denom, value=step_size)

    def close(self, *, set_grads: bool = True) -> None:
        """The parameters, moments and step counts back into their own tensors; the last step's
        clipped gradients into the parameters' ``.grad``, where ``clip_grad_norm_`` leaves them."""
        sizes = [p.numel() for p in self.params]
        for dst, src in zip(self.exp_avgs, self.exp_avg.split(sizes), strict=True):
            dst.copy_(src.view_as(dst))
        for dst, src in zip(self.exp_avg_sqs, self.exp_avg_sq.split(sizes), strict=True):
            dst.copy_(src.view_as(dst))
        for s in self.state_steps:
            s.fill_(self.t)
        for p, data in zip(self.params, self.param_data, strict=True):
            data.copy_(p.data)
            p.data = data
        if self.stepped and set_grads:
            for p, v in zip(self.params, self.grad_views, strict=True):
                p.grad = v
