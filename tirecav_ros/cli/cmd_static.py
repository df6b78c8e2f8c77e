"""``tirecav static``: the static contact state of the tire on the road."""

import argparse

import numpy as np

from tirecav_core.contact import contact_patch, StaticContact
from tirecav_core.structure import Structure
from tirecav_ros.cli.common import add_config_args, load_config, write_json


def register(subparsers) -> None:
    """Add the ``static`` subcommand."""
    p = subparsers.add_parser('static', help='patch angle, static wheel load, peak pressure')
    add_config_args(p)
    p.add_argument('--json', action='store_true', help='print JSON')
    p.set_defaults(func=run)


def static_state(config) -> dict:
    """Return the static contact results as a dict (SI units, angle in degrees)."""
    patch = contact_patch(config.tire, config.contact, config.model.contact_points)
    structure = Structure(config.tire, config.model, patch)
    contact = StaticContact.solve(structure, config.contact)
    return {
        'static_depth_m': config.contact.static_depth,
        'patch_half_angle_deg': contact.half_angle_deg,
        'wheel_load_n': contact.wheel_load,
        'contact_force_n': float(contact.contact_force[2]),
        'peak_contact_pressure_pa': contact.peak_pressure,
        'preload_wrench': [float(v) for v in contact.preload],
        'contact_stiffness_n_per_m': float(
            (structure.output_basis @ contact.unit_field)[2]),
    }


def run(args: argparse.Namespace) -> int:
    """Print the static contact state."""
    state = static_state(load_config(args))
    if args.json:
        write_json(state)
        return 0
    print(f'static depth           {state["static_depth_m"] * 1e3:10.2f} mm')
    print(f'patch half-angle       {state["patch_half_angle_deg"]:10.2f} deg')
    print(f'static wheel load      {state["wheel_load_n"]:10.1f} N')
    print(f'peak contact pressure  {state["peak_contact_pressure_pa"] / 1e3:10.1f} kPa')
    print(f'static stiffness       {state["contact_stiffness_n_per_m"] / 1e3:10.1f} kN/m')
    print('preload (fx fy fz mx my mz) ' + ' '.join(
        f'{v:.4g}' for v in np.asarray(state['preload_wrench'])))
    return 0
