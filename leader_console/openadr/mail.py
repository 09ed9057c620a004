"""Mail to the manager through the campus's SMTP relay (optional, beside ``--notify``).

A plain ``smtplib`` client, so no dependency is added: one message per notice, STARTTLS when
asked (required off loopback unless ``--insecure``), login when a user is given.  It blocks,
so :mod:`leader_console.openadr.notify` runs it in a thread with a timeout.
"""

from __future__ import annotations

import smtplib
from dataclasses import dataclass
from email.message import EmailMessage

SMTP_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class MailSettings:
    host: str
    port: int
    sender: str
    to: tuple[str, ...]
    starttls: bool = False
    user: str | None = None
    password: str | None = None


def message(settings: MailSettings, subject: str, body: str) -> EmailMessage:
    mail = EmailMessage()
    mail["From"], mail["To"], mail["Subject"] = settings.sender, ", ".join(settings.to), subject
    mail.set_content(body)
    return mail


def send_mail(settings: MailSettings, subject: str, body: str) -> None:
    """Send one message; raises ``OSError``/``smtplib.SMTPException`` on failure."""
    with smtplib.SMTP(settings.host, settings.port, timeout=SMTP_TIMEOUT_S) as smtp:
        if settings.starttls:
            smtp.starttls()
        if settings.user is not None:
            smtp.login(settings.user, settings.password or "")
        smtp.send_message(message(settings, subject, body))
