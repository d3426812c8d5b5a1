"""The simulator's models: the vehicle (1)-(3) (``plant``), its navigation sensors (``sensors``),
the seabed b(x) (``seabed``), the altimeter and DVL beams over it (``rangers``), the fin servo
(``servo_model``, ``servo_chain``). No process, no socket: the processes and the in-process run
use them."""
