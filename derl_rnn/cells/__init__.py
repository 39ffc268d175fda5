"""Recurrent cells a policy can be built from, by name.

Every cell is a Keras layer usable as ``keras.layers.RNN(cell)``: it has a
``state_size``, an int ``output_size`` and ``call(inputs, states)`` returning
``(output, new_states)``. The policy flattens whatever state structure a cell
has into one vector, so any Keras RNN cell plugs in here.

The closed-form continuous-time cell (cfc) and the Legendre memory unit (lmu, whose
linear ODE is solved exactly over the step) have no solver: each maps a state to the
state one env step of length ``dt`` later in one pass, so of the options below they
take only dt and, like gru and lstm, ignore the rest.

The ODE cells (``registry.ode_kinds()``) integrate their ODE over one env step of length ``dt`` as their
constructor arguments say (``cells/ode.py``): the solver (euler, rk4, semi_implicit [LTC only],
adaptive dopri), its sub-steps, and the gradient (bptt through the solver, or the adjoint method,
whose memory does not grow with the sub-steps). The README's results compare their accuracy,
speed and memory.

Of the LTCs, "ltc" is the centred LTC (``ltc_centred.py``), which remembers and holds what it
learns; "ltc_report" is the report's per-neuron LTC (``ltc.py``), "ltc_tanh" the same with the
report's tanh, "ltc_synaptic" Hasani et al.'s per-synapse LTC.

The kinds are declared once, in ``registry`` (no TensorFlow: the config reads its choices there),
and ``make.make_cell`` builds them; the cells themselves need TensorFlow and Keras only.
"""
