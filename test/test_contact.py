"""ContactMonitor: hysteresis on the measured normal forces, staleness, bad input refused."""

from __future__ import annotations

import math

import pytest

from bcr_hop_planner.control.contact import ContactMonitor, ContactSettings
from bcr_hop_planner.exceptions import ConfigError

WEIGHT = 7.5 * 9.8


def test_touchdown_and_lift_off_follow_the_thresholds_with_hysteresis():
    monitor = ContactMonitor(WEIGHT)
    touch, leave = (ContactSettings().touchdown_fraction * WEIGHT,
                    ContactSettings().liftoff_fraction * WEIGHT)
    monitor.push('left', 0.0, 0.0)
    monitor.push('right', 0.0, 0.0)
    assert monitor.both_off(0.0) is True and monitor.any_contact(0.0) is False
    monitor.push('left', 0.002, 0.5 * (touch + leave))  # in the band: still off
    assert not monitor.in_contact('left')
    monitor.push('left', 0.004, touch)
    assert monitor.in_contact('left') and monitor.any_contact(0.004) is True
    monitor.push('left', 0.006, 0.5 * (touch + leave))  # in the band: still on
    assert monitor.in_contact('left')
    monitor.push('left', 0.008, 0.999 * leave)
    assert not monitor.in_contact('left')


def test_stale_forces_make_the_contact_unknown():
    monitor = ContactMonitor(WEIGHT, ContactSettings(max_age_s=0.01))
    assert monitor.any_contact(0.0) is None  # nothing measured yet
    monitor.push('left', 0.0, WEIGHT)
    assert monitor.any_contact(0.0) is None  # the right sole never reported
    monitor.push('right', 0.0, WEIGHT)
    assert monitor.any_contact(0.01) is True
    assert monitor.any_contact(0.0101) is None and monitor.both_off(0.02) is None


def test_an_older_message_arriving_late_changes_nothing():
    monitor = ContactMonitor(WEIGHT)
    monitor.push('left', 0.01, WEIGHT)
    monitor.push('left', 0.005, 0.0)
    assert monitor.in_contact('left') and monitor.force_n('left') == WEIGHT


@pytest.mark.parametrize('side, stamp, force', [
    ('middle', 0.0, 1.0), ('left', math.nan, 1.0), ('left', 0.0, math.inf),
    ('right', 0.0, math.nan)])
def test_bad_samples_are_config_errors(side, stamp, force):
    with pytest.raises(ConfigError):
        ContactMonitor(WEIGHT).push(side, stamp, force)


@pytest.mark.parametrize('kwargs', [
    {'touchdown_fraction': 0.02, 'liftoff_fraction': 0.05}, {'liftoff_fraction': 0.0},
    {'max_age_s': 0.0}, {'max_age_s': math.nan}, {'liftoff_grace_s': -1.0},
    {'touchdown_fraction': True}])
def test_bad_settings_are_config_errors(kwargs):
    with pytest.raises(ConfigError, match='contact'):
        ContactSettings(**kwargs)


def test_a_weight_must_be_positive():
    with pytest.raises(ConfigError, match='weight'):
        ContactMonitor(0.0)
